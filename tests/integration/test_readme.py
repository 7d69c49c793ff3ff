"""What the README tells a new user: its "Your own data" commands run as written, and it names
every notebook and the extra that installs Jupyter for them."""

from __future__ import annotations

import re
import shlex
import tomllib
from pathlib import Path

import numpy as np

from studies.cli import main

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _section(title):
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## )", README, re.S | re.M)
    assert match, f"README has no section {title!r}"
    return match.group(1)


def _own_data_commands():
    block = re.search(r"```\n(.*?)```", _section("Your own data"), re.S).group(1)
    return [shlex.split(line) for line in block.splitlines() if line.startswith("axbycz ")]


def test_own_data_commands_need_no_init():
    """``auto`` picks sdp on files without a hand-eye group: the README must not ask for it."""
    commands = _own_data_commands()
    assert [c[1] for c in commands[:3]] == ["convert", "calibrate", "report"]
    assert all("--init" not in c for c in commands), commands


def test_own_data_commands_run_as_written(nao, tmp_path, monkeypatch, capsys):
    """convert and calibrate as the README prints them, on 4x4 text files of every 5th NAO row."""
    monkeypatch.chdir(tmp_path)
    commands = {c[1]: c[1:] for c in _own_data_commands()}
    convert = commands["convert"]
    for flag, T in zip(("--A", "--B", "--C"), (nao.A, nao.B, nao.C)):
        np.savetxt(convert[convert.index(flag) + 1], T[::5].reshape(-1, 4), fmt="%.8g")
    assert main(convert) == 0
    assert main(commands["calibrate"]) == 0
    out = capsys.readouterr().out
    # the data hold no hand-eye group, so auto ran the certified SDP relaxation, as the text says
    assert "initializer sdp (auto:" in out and "method=sdp+ml" in out
    assert Path(commands["calibrate"][commands["calibrate"].index("--export") + 1]).exists()


def test_readme_names_every_notebook_and_their_extra():
    notebooks = sorted(p.name for p in (ROOT / "studies" / "notebooks").glob("*.ipynb"))
    assert len(notebooks) >= 5
    missing = [name for name in notebooks if f"`{name}`" not in README]
    assert not missing, f"README does not name {missing}"
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    names = {re.match(r"[A-Za-z0-9_.-]+", req).group(0) for req in extras["notebooks"]}
    assert {"jupyter", "nbclient", "ipykernel"} <= names
    assert 'pip install -e ".[notebooks]"' in README
