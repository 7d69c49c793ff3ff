"""``axbycz validate`` through studies.cli.main."""

import json
import time

import pytest

from studies.cli import main


@pytest.fixture(scope="module")
def datafile(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "sim.npz"
    assert main(["simulate", "--out", str(path), "--n", "40", "--seed", "4", "--gaussian"]) == 0
    return path


def test_validate_json(datafile, capsys):
    capsys.readouterr()
    argv = ["validate", str(datafile), "--splits", "4", "--json", "--target", "0,0,150"]
    assert main([*argv, "--mc-trials", "20000"]) == 0
    res = json.loads(capsys.readouterr().out)
    v = res["validation"]
    assert v["scheme"] == "folds" and v["held_out_evaluations"] == 40 and v["splits"] == 4
    for part in ("rotation", "translation"):
        lo, hi = v["coverage_interval_95"][part]
        assert 0 <= lo <= v["coverage"][part] <= hi <= 1
        assert v["verdicts"][part] in ("held", "failed", "conservative")
    assert "Residuals are not accuracy" in res["note"]
    assert res["verdict"] in ("ok", "warning") and isinstance(res["reasons"], list)
    g = res["gum"]
    assert len(g["combined_standard_uncertainty_mm"]) == 3 and g["monte_carlo"]["trials"] >= 20000
    assert any(r["source"] == "model misfit (validation)" for r in g["rows"])


def test_validate_text_random_splits(datafile, capsys):
    capsys.readouterr()
    assert main(["validate", str(datafile), "--splits", "3", "--fraction", "0.7"]) == 0
    out = capsys.readouterr().out
    assert "3 random splits (training 70 %)" in out and "validation verdict: rotation:" in out
    # the data's verdict as every command prints it, the validation's apart from it
    verdicts = [line for line in out.splitlines() if line.startswith("verdict:")]
    assert len(verdicts) == 1 and verdicts[0].split()[1] in ("ok", "warning"), verdicts
    # the file in words, not the data set's repr
    assert out.startswith(f"{datafile}: 40 joint measurements") and "CalibrationData(" not in out
    assert "PIT histogram, translation" in out and "cpu time" in out


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--fraction", "1.5"], "fraction"),
        (["--splits", "0"], "splits"),
        (["--target", "0,0,150", "--k", "two"], "--k"),
        (["--target", "0,0,150", "--mc-trials", "10"], "--mc-trials"),
        (["--target", "0,0", "--json"], "--target"),
        (["--target", "0,0,150", "--frame", "Q"], "--frame"),
        (["--target", "0,0,150", "--frame", "E", "--tracker-in-loop"], "--tracker-in-loop"),
        (["--target", "0,0,150", "--robot-sd=-1,0"], "--robot-sd"),
    ],
)
def test_validate_errors_are_one_line(datafile, capsys, extra, match):
    assert main(["validate", str(datafile), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("axbycz: error:") and match in err[0], err


@pytest.mark.slow
def test_validate_nao_ten_folds_within_30_s_cpu(capsys):
    """The issue's budget: ``axbycz validate nao`` at K = 10 in <= 30 s of CPU time."""
    t0 = time.process_time()
    assert main(["validate", "nao", "--splits", "10"]) == 0
    assert time.process_time() - t0 <= 30
    assert "verdict:" in capsys.readouterr().out


def test_validate_judges_the_data_as_every_command(tmp_path, capsys):
    """B inverted: no X, Y, Z explains the file; validate refuses it (exit 3) as calibrate does,
    and with --accept-inconsistent its output is marked."""
    from relax import CalibrationData
    from relax.io import save
    from relax.se3 import inverse_transform
    from studies.simulate import simulate

    d = simulate(30, 0, rng=1).data
    path = save(CalibrationData(d.A, inverse_transform(d.B), d.C), tmp_path / "inverted_b.csv")
    capsys.readouterr()
    assert main(["validate", str(path), "--splits", "3"]) == 3
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert cap.out == "" and len(err) == 1 and err[0].startswith("axbycz: error: inconsistent")
    assert main(["validate", str(path), "--splits", "3", "--accept-inconsistent"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("INCONSISTENT DATA") and "\nverdict: inconsistent" in out
    assert "validation verdict: rotation:" in out
