"""The ``axbycz`` start-up imports what a command uses, not every optional dependency.

Checked in a fresh interpreter by the modules present in ``sys.modules`` (a timing would depend
on the machine's load; ``python -m studies.bench.startup`` measures those): ``--help`` imports no
scipy at all; ``calibrate FILE`` (the refiner's LAPACK needs scipy.linalg) and reading every
initializer's entry point import none of cvxpy, matplotlib, emcee, h5py, pandas, scipy.optimize,
scipy.stats, scipy.sparse.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

UNUSED = (
    "cvxpy",
    "matplotlib",
    "emcee",
    "h5py",
    "pandas",
    "scipy.optimize",
    "scipy.stats",
    "scipy.sparse",
)

_SCRIPT = """
import contextlib, io, json, sys
from studies.cli import main

def run(*argv):
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        try:
            code = main(list(argv))
        except SystemExit as exc:
            code = exc.code
    return code, sorted(m for m in sys.modules if m.split(".")[0] in {top})

report = {{}}
report["help"] = run("--help")
report["calibrate"] = run("calibrate", sys.argv[1])
import relax.registry
names = sorted(relax.registry.initializers())
report["initializers"] = (names, sorted(m for m in sys.modules if m.split(".")[0] in {top}))
print(json.dumps(report))
"""


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    from relax.io import save
    from studies.simulate import TABLE2, simulate

    path = tmp_path_factory.mktemp("startup") / "sim.csv"
    save(simulate(40, 10, TABLE2, rng=0).data, path)
    top = {"scipy", "cvxpy", "matplotlib", "emcee", "h5py", "pandas"}
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT.format(top=top), str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_help_imports_no_scipy(imported):
    code, modules = imported["help"]
    assert code == 0
    assert modules == []


def test_calibrate_imports_only_what_it_uses(imported):
    code, modules = imported["calibrate"]
    assert code == 0
    assert "scipy.linalg" in modules  # the probe sees what is imported
    assert [m for m in modules if m.startswith(UNUSED)] == []


def test_every_initializer_loads_without_the_solvers(imported):
    names, modules = imported["initializers"]
    assert {"dq", "kron", "sdp", "sdp-xy", "wu"} <= set(names)
    assert [m for m in modules if m.startswith(UNUSED)] == []
