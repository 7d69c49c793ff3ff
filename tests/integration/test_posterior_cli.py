"""``axbycz posterior`` and ``axbycz report`` through studies.cli.main."""

import json

import numpy as np
import pytest

from studies.cli import main


@pytest.fixture(scope="module")
def datafile(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "sim.npz"
    assert main(["simulate", "--out", str(path), "--n", "30", "--seed", "4", "--gaussian"]) == 0
    return path


def _one_line_error(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("axbycz: error:") and match in err[0], err


def test_posterior_json_and_samples(datafile, tmp_path, capsys):
    out = tmp_path / "draws.npz"
    capsys.readouterr()
    assert main(["posterior", str(datafile), "--json", "--samples", str(out), "--seed", "1"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert len(res["intervals_95"]) == 18 and np.shape(res["cov_delta"]) == (18, 18)
    assert res["diagnostics"]["converged"] and res["diagnostics"]["ess_min"] > 2000
    with np.load(out) as f:
        X, Y, Z, delta = f["X"], f["Y"], f["Z"], f["delta"]
    S = delta.shape[0]
    assert X.shape == Y.shape == Z.shape == (S, 4, 4) and S == res["diagnostics"]["draws"]
    R = Y[:, :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-10
    )
    # the draws scatter around the estimate by the reported posterior sd (translation of Y, mm)
    sd_mm = np.std(Y[:, :3, 3] - np.array(res["Y"])[:3, 3], axis=0) * 1e3
    reported = [i["sd"] for i in res["intervals_95"][9:12]]
    np.testing.assert_allclose(np.sort(sd_mm), np.sort(reported), rtol=0.5)


def test_posterior_text_output(datafile, capsys):
    assert (
        main(
            [
                "posterior",
                str(datafile),
                "--noise-B",
                "0.5,0.5",
                "--noise-A",
                "0.25,0.25",
                "--noise-C",
                "0.25,0.25",
                "--seed",
                "2",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert (
        "95% credible intervals" in out
        and "Z.vz" in out
        and "converged" in out
        and "noise model: given (--noise-*)" in out
        and "noise=" not in out  # one name for the noise model, not also the sampler's mode
    )
    assert out.startswith(f"{datafile}: ") and "CalibrationData(" not in out  # the file in words


def test_posterior_noise_choice(datafile, capsys):
    """--noise-estimate B: B's scales only, said in --json and in the text; the default is auto."""
    capsys.readouterr()
    assert main(["posterior", str(datafile), "--noise-estimate", "B", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["noise_selection"]["requested"] == "B" and res["noise_selection"]["model"] == "B"
    assert res["diagnostics"]["noise_mode"] == "marginal" and "noise_A" not in res
    assert main(["posterior", str(datafile), "--noise-estimate", "B", "--max-steps", "200"]) == 0
    assert "noise model: B (B scales unknown, sampled; requested B" in capsys.readouterr().out


def test_posterior_bad_input(datafile, tmp_path, capsys):
    _one_line_error(capsys, ["posterior", str(tmp_path / "missing.npz")], "")
    _one_line_error(
        capsys, ["posterior", str(datafile), "--samples", str(tmp_path / "x.txt")], "--samples"
    )
    existing = tmp_path / "old.npz"
    existing.write_bytes(b"keep")
    _one_line_error(capsys, ["posterior", str(datafile), "--samples", str(existing)], "overwrite")
    assert existing.read_bytes() == b"keep"
    _one_line_error(capsys, ["posterior", str(datafile), "--noise-B", "half"], "--noise-B")
    _one_line_error(capsys, ["posterior", str(datafile), "--walkers", "7"], "walkers")


def test_report_bad_input(datafile, tmp_path, capsys):
    _one_line_error(
        capsys, ["report", str(datafile), "--target", "1,2", "--out", str(tmp_path)], "--target"
    )
    _one_line_error(
        capsys,
        ["report", str(datafile), "--target", "1,2,3", "--frame", "Q", "--out", str(tmp_path)],
        "--frame",
    )
    _one_line_error(
        capsys,
        [
            "report",
            str(datafile),
            "--target",
            "1,2,3",
            "--tracker-mm",
            "-1",
            "--out",
            str(tmp_path),
        ],
        "--tracker-mm",
    )
    f = tmp_path / "file"
    f.write_text("")
    _one_line_error(
        capsys, ["report", str(datafile), "--target", "1,2,3", "--out", str(f)], "folder"
    )


def test_report_tracker_term_estimated_from_B_in_json(datafile, tmp_path, capsys):
    """--tracker-in-loop without --tracker-mm: the tracker term comes from B's estimated noise,
    shown with its source in --json and in the report; a frame no marker carries is refused."""
    out = tmp_path / "rep"
    argv = ["report", str(datafile), "--target", "0,0,150", "--out", str(out), "--seed", "1"]
    capsys.readouterr()
    assert main(argv + ["--tracker-in-loop", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    b = res["budget"]
    assert b["tracker_source"].startswith("estimated from B's noise") and b["tracker_95_mm"] > 0
    terms = b["calibration_95_mm"] ** 2 + b["tracker_95_mm"] ** 2 + b["robot_95_mm"] ** 2
    assert b["total_95_mm"] == pytest.approx(np.sqrt(terms))
    assert "estimated from B&#x27;s noise" in (out / "report.html").read_text()
    _one_line_error(
        capsys, argv + ["--frame", "E", "--tracker-in-loop", "--force"], "--tracker-in-loop"
    )
