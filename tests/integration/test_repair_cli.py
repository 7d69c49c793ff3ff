"""``axbycz repair`` and ``convert --repair``: exit codes, never FILE, the sidecar, words, JSON.

The pose files are written with scipy's ``Rotation`` (scalar-last), independently of the code
under test; the planted mistakes come from :mod:`studies.planted`.
"""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from relax.data import CalibrationData
from relax.io import load, save
from relax.se3 import exp_se3
from studies.cli import main
from studies.planted import plant
from studies.simulate import simulated_set


@pytest.fixture(scope="module")
def clean():
    return simulated_set(21, n=40)[0]


def test_repair_exchanged(tmp_path, clean, capsys):
    src, out = tmp_path / "in.csv", tmp_path / "fixed.csv"
    save(plant(clean, "robots exchanged"), src)
    before = src.read_bytes()
    assert main(["repair", str(src), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "robots 1 and 2 exchanged" in text and "repaired" in text
    assert src.read_bytes() == before
    fixed = load(out)
    assert np.allclose(fixed.A, clean.A, atol=1e-12) and np.allclose(fixed.C, clean.C, atol=1e-12)
    side = json.loads((tmp_path / "fixed.csv.repair.json").read_text())
    assert side["verdict"] == "repaired" and side["changes"] == [
        "robots 1 and 2 exchanged (A <-> C)"
    ]
    # an existing output is refused without --force, in one line
    assert main(["repair", str(src), "--out", str(out)]) == 2
    assert "pass --force" in capsys.readouterr().err
    assert main(["repair", str(src), "--out", str(out), "--force", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert {"verdict", "changes", "table", "margin", "held_still"} <= set(rep)
    assert rep["table"][0]["delta"] == 0.0 and rep["margin"] >= rep["decisive"]


def test_repair_clean_and_no_fit(tmp_path, clean, capsys):
    src, out = tmp_path / "clean.csv", tmp_path / "same.csv"
    save(clean, src)
    assert main(["repair", str(src), "--out", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["verdict"] == "nothing to repair" and rep["changes"] == []
    assert np.allclose(load(out).B, clean.B, atol=1e-12)
    # unrelated A, B, C: exit 1, nothing written
    rng = np.random.default_rng(0)
    save(CalibrationData(*exp_se3(rng.standard_normal((3, 15, 6)))), tmp_path / "junk.csv")
    assert main(["repair", str(tmp_path / "junk.csv"), "--out", str(tmp_path / "j.csv")]) == 1
    assert not (tmp_path / "j.csv").exists()
    assert main(["repair", str(src), "--out", str(src), "--force"]) == 2
    assert "differ from the input" in capsys.readouterr().err


def test_convert_repair_quaternion_order(tmp_path, clean, capsys):
    """Pose files written w, x, y, z and read as x, y, z, w: convert --repair reads them right."""
    args = []
    for m in "ABC":
        T = getattr(clean, m)
        q = Rotation.from_matrix(T[:, :3, :3]).as_quat()[:, [3, 0, 1, 2]]
        path = tmp_path / f"{m}.txt"
        np.savetxt(path, np.hstack([T[:, :3, 3], q]), fmt="%.17g")
        args += [f"--{m}", str(path)]
    out = tmp_path / "data.csv"
    assert main(["convert", *args, "--out", str(out), "--repair"]) == 0
    assert "A's quaternions read as wxyz (not xyzw)" in capsys.readouterr().out
    got = load(out)
    for m in "ABC":
        assert np.allclose(getattr(got, m), getattr(clean, m), atol=1e-9)
    side = json.loads((tmp_path / "data.csv.repair.json").read_text())
    assert len(side["changes"]) == 3
