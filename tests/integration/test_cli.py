"""The command line: calibrate, simulate, demo, methods, bench, and one-line errors on bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from relax.io import save
from studies.cli import main
from studies.simulate import Noise, simulate


@pytest.fixture
def sim_csv(tmp_path):
    sim = simulate(n=40, m=20, noise=Noise(), rng=3)
    return save(sim.data, tmp_path / "sim.csv"), sim


def test_calibrate_json_recovers_truth(sim_csv, capsys):
    path, sim = sim_csv
    assert main(["calibrate", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for k, T in zip("XYZ", sim.truth):
        np.testing.assert_allclose(np.array(out[k]), T, atol=1e-9)
    assert "diagnostics" in out and out["method"] == "dq+ml"
    assert out["diagnostics"]["init"]["sign_flips"] >= 0
    assert main(["calibrate", str(path), "--no-refine", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["method"] == "dq"


def test_calibrate_human_readable(sim_csv, capsys):
    path, _ = sim_csv
    assert main(["calibrate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "X =" in out and "Y =" in out and "Z =" in out and "B residuals: median" in out


def test_simulate_writes_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "d.npz"
    truth = tmp_path / "t.json"
    assert (
        main(["simulate", "--out", str(out), "--n", "15", "--m", "5", "--truth-out", str(truth)])
        == 0
    )
    assert out.exists() and len(json.loads(truth.read_text())["X"]) == 4
    before = out.read_bytes()
    assert main(["simulate", "--out", str(out)]) == 2
    assert "Refusing to overwrite" in capsys.readouterr().err
    assert out.read_bytes() == before


def test_demo_small(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "demo"), "--trials", "2", "--sizes", "10,30"]) == 0
    out = capsys.readouterr().out
    assert "dq+ml" in out and (tmp_path / "demo" / "figure2.png").stat().st_size > 10_000
    assert (
        main(["demo", "--out", str(tmp_path / "demo"), "--trials", "2", "--sizes", "10"]) == 2
    )  # no overwrite


def test_methods_lists_references(capsys):
    assert main(["methods"]) == 0
    assert "doi.org/10.3390/s22051861" in capsys.readouterr().out


def test_bench_quick_runs():
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "studies.bench.methods",
            "--sizes",
            "30",
            "--methods",
            "dq",
            "--quick",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0 and "initializer  dq" in r.stdout and "refiner      ml" in r.stdout


def test_bench_says_in_one_line_why_a_method_cannot_run():
    """fu needs a C-fixed group, which the benchmark's simulation has not."""
    r = subprocess.run(
        [sys.executable, "-m", "studies.bench.methods", "--sizes", "30", "--methods", "fu"]
        + ["--quick"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    (line,) = [ln for ln in r.stdout.splitlines() if "skipped" in ln]
    assert line.strip().startswith("skipped fu at n = 30:") and "C-fixed group" in line
    assert "concatenate" not in r.stdout + r.stderr
    assert "initializer  fu" not in r.stdout


def _csv_rows(path):
    return path.read_text().splitlines()


@pytest.mark.parametrize("case", ["malformed", "nan", "non_rotation", "mismatched"])
def test_bad_input_gives_one_line_error_and_nonzero_exit(sim_csv, tmp_path, case):
    path, sim = sim_csv
    if case == "malformed":
        lines = _csv_rows(path)
        bad = tmp_path / "bad.csv"
        bad.write_text("\n".join(lines[:3] + [lines[3].rsplit(",", 2)[0]]) + "\n")
        expect = "Expected 22 fields in row 4"
    elif case == "nan":
        B = sim.data.B.copy()
        B[5, 1, 3] = np.nan
        bad = tmp_path / "bad.npz"
        np.savez(bad, A=sim.data.A, B=B, C=sim.data.C)
        expect = "`B[5]` contains nan"
    elif case == "non_rotation":
        A = sim.data.A.copy()
        A[2, :3, :3] *= 1.1
        bad = tmp_path / "bad.npz"
        np.savez(bad, A=A, B=sim.data.B, C=sim.data.C)
        expect = "rotation of `A[2]`"
    else:
        bad = tmp_path / "bad.npz"
        np.savez(bad, A=sim.data.A, B=sim.data.B[:-1], C=sim.data.C)
        expect = "Expected `B` to hold 40 transforms"
    r = subprocess.run(
        [sys.executable, "-m", "studies.cli", "calibrate", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("axbycz: error: ") and expect in err[0], r.stderr
    assert "Traceback" not in r.stderr


def test_help_of_every_subcommand(capsys):
    from studies.cli import _commands

    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    for mod in _commands():
        with pytest.raises(SystemExit) as e:
            main([mod.NAME, "--help"])
        assert e.value.code == 0, mod.NAME
    assert "posterior" in capsys.readouterr().out
