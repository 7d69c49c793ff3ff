"""The command line: calibrate, simulate, demo, methods, bench, and one-line errors on bad input."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from relax.calibrate import calibrate
from relax.io import load, save
from relax.metrics import b_errors, summarize_b_errors
from studies.cli import main
from studies.simulate import B_ONLY, Noise, simulate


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


def _printed(out):
    """The X, Y, Z matrices (4x4 each) and the B residual figures of ``calibrate``'s text."""
    lines = out.splitlines()
    mats = {}
    for k in "XYZ":
        i = lines.index(f"{k} =")
        rows = lines[i + 1 : i + 5]
        mats[k] = np.array([[float(v) for v in ln.strip(" []").split()] for ln in rows])
    m = re.search(
        r"B residuals: median (\S+) deg, (\S+) mm; RMS (\S+) deg, (\S+) mm "
        r"\(n = (\d+): (\d+) joint \+ (\d+) held-still\)",
        out,
    )
    return mats, [float(v) for v in m.groups()]


def test_calibrate_human_readable(sim_csv, tmp_path, capsys):
    # Noise-free: the printed matrices are the truth to the 6 printed decimals (rounding: 5e-7).
    path, sim = sim_csv
    assert main(["calibrate", str(path)]) == 0
    mats, figures = _printed(capsys.readouterr().out)
    for k, T in zip("XYZ", sim.truth):
        np.testing.assert_allclose(mats[k], T, atol=5e-7 + 1e-9)
    # every row the fit used: the 40 joint rows and the 20 (paired) hand-eye rows
    assert figures == [0.0, 0.0, 0.0, 0.0, 60, 40, 20]
    # Noisy: the printed text is the library's estimate and its B errors (relax.metrics), to the
    # printed precision (6 decimals for the matrices, 4 for the figures: half a unit of each).
    noisy = simulate(n=40, m=20, noise=B_ONLY, rng=3)
    path = save(noisy.data, tmp_path / "noisy.csv")
    assert main(["calibrate", str(path)]) == 0
    mats, figures = _printed(capsys.readouterr().out)
    data = load(path)
    est = calibrate(data)
    for k, T in zip("XYZ", est.transforms):
        np.testing.assert_allclose(mats[k], T, atol=5e-7 + 1e-9)
    want = summarize_b_errors(b_errors(*data.measurements(), *est.transforms))
    keys = [f"{s}_{q}" for s in ("median", "rms") for q in ("rotation_deg", "translation_mm")]
    np.testing.assert_allclose(figures[:4], [want[k] for k in keys], atol=5e-5 + 1e-9)
    assert figures[4:] == [want["n"], 40, 20] == [60, 40, 20]
    assert figures[0] > 0.05  # B noise 0.2 deg per axis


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
