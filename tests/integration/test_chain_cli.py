"""``--chain`` on the command line: round trips on written CSV and npz files for three chains,
the text summary against the JSON, one-line errors with the exit codes of relax.quality, the
refusals of the commands that serve only A X B = Y C Z, and the default chain's output
unchanged."""

import json
import re

import numpy as np
import pytest

import relax
from relax.chain import ChainData
from relax.io import load_streams, save, save_streams
from relax.se3 import exp_se3
from studies.cli import main
from studies.simulate import B_ONLY, Noise, simulate
from tests.unit.relax.test_chain import simulate as simulate_chain

CHAINS = ["A X B = Y", "A X = Y B", "A X B Y = Z C W D"]
_NOISE = np.array([1e-3] * 3 + [5e-4] * 3)


def _write(tmp_path, equation, n=30, noise=True, suffix=".csv", seed=0, **kw):
    rng = np.random.default_rng(seed)
    chain, U, streams = simulate_chain(equation, n, rng)
    if noise:
        S = chain.measured
        streams[S] = streams[S] @ exp_se3(rng.normal(size=(n, 6)) * _NOISE)
    path = save_streams(ChainData(streams), tmp_path / f"chain{suffix}", **kw)
    return chain, U, path


def _json(capsys, *argv):
    assert main(["calibrate", *map(str, argv), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("equation", CHAINS)
@pytest.mark.parametrize(
    "suffix, layout", [(".csv", "quaternion"), (".csv", "matrix"), (".npz", "quaternion")]
)
def test_round_trip_exact_on_noise_free_files(tmp_path, capsys, equation, suffix, layout):
    chain, U, path = _write(tmp_path, equation, noise=False, suffix=suffix, layout=layout)
    out = _json(capsys, path, "--chain", equation)
    assert out["chain"] == equation and out["verdict"] == "ok"
    for name, T in zip(chain.unknowns, U):
        assert np.abs(np.array(out[name]) - T).max() <= 1e-9
    assert set(out["standard_errors"]) == set(chain.unknowns)
    assert np.array(out["covariance"]).shape == (6 * len(U), 6 * len(U))


@pytest.mark.parametrize("equation", CHAINS)
def test_noisy_file_as_the_library_and_the_text_as_the_json(tmp_path, capsys, equation):
    chain, U, path = _write(tmp_path, equation)
    out = _json(capsys, path, "--chain", equation)
    ref = relax.calibrate(load_streams(path), chain=equation)
    for name in chain.unknowns:
        np.testing.assert_allclose(np.array(out[name]), ref[name], atol=1e-12)
    # auto's first initializer of the chain (shah on the robot-world chains, else linear)
    assert out["diagnostics"]["init_choice"]["used"] == ref.diagnostics["init_choice"]["used"]
    assert main(["calibrate", str(path), "--chain", equation]) == 0
    text = capsys.readouterr().out
    assert "verdict: ok" in text and f"initializer {ref.diagnostics['init_choice']['used']}" in text
    assert f"{chain.measured} residuals: median" in text
    se = ref.standard_errors()
    for name in chain.unknowns:
        m = re.search(
            rf"^{name}: rotation ([\d.]+) deg about \(([-\d., ]+)\).*\n"
            rf"\s+translation \(([-\d., ]+)\) mm\n"
            rf"\s+standard errors: rotation ([\d.]+) deg, translation ([\d.]+) mm",
            text,
            re.M,
        )
        assert m is not None, name
        angle, axis = float(m[1]), np.array(m[2].split(","), float)
        R = np.array(out[name])[:3, :3]
        # the printed axis-angle rebuilt with scipy's independent exponential map
        from scipy.spatial.transform import Rotation

        rv = Rotation.from_rotvec(np.radians(angle) * axis).as_matrix()
        assert np.abs(rv - R).max() < 1e-5
        np.testing.assert_allclose(
            np.array(m[3].split(","), float), 1e3 * np.array(out[name])[:3, 3], atol=1e-4
        )
        assert float(m[4]) == pytest.approx(se[name]["rotation_deg"], abs=1e-4)
        assert float(m[5]) == pytest.approx(se[name]["translation_mm"], abs=1e-4)
    # the estimated noise of the measured stream near the simulated 0.0573 deg, 0.5 mm
    rot, tr = out["diagnostics"]["noise"]["scales"][chain.measured]
    assert 0.7 < rot / 1e-3 < 1.3 and 0.7 < tr / 5e-4 < 1.3


def test_robust_on_the_command_line(tmp_path, capsys):
    rng = np.random.default_rng(3)
    chain, U, streams = simulate_chain("A X B = Y", 30, rng)
    B = streams["B"] @ exp_se3(rng.normal(size=(30, 6)) * _NOISE)
    B[[4, 9]] = B[[4, 9]] @ exp_se3(np.array([[0.3, 0, 0, 0.05, 0, 0]] * 2))
    path = save_streams(ChainData({**streams, "B": B}), tmp_path / "o.csv")
    out = _json(capsys, path, "--chain", "A X B = Y", "--robust")
    assert np.flatnonzero(~np.array(out["diagnostics"]["inliers"])).tolist() == [4, 9]
    # the consensus hypotheses come from auto's first initializer of the chain (shah, else linear)
    first = relax.calibrate(load_streams(path), chain="A X B = Y", refine=False).method
    assert out["method"] == f"consensus({first})+ml[huber]"


def test_inconsistent_chain_data_refused_or_marked(tmp_path, capsys):
    rng = np.random.default_rng(4)
    chain, U, streams = simulate_chain("A X = Y B", 30, rng)
    streams["B"] = exp_se3(rng.normal(size=(30, 6)))  # B not of this chain
    path = save_streams(ChainData(streams), tmp_path / "bad.npz")
    assert main(["calibrate", str(path), "--chain", "A X = Y B"]) == 3
    err = capsys.readouterr().err
    assert err.startswith("axbycz: error: inconsistent data: no X, Y fits")
    assert main(["calibrate", str(path), "--chain", "A X = Y B", "--accept-inconsistent"]) == 0
    assert "INCONSISTENT" in capsys.readouterr().err


@pytest.mark.parametrize(
    "equation, extra, code, match",
    [
        ("A X B", [], 2, "one '='"),
        ("A X B = Y C", [], 2, "stream C of 'A X B = Y C' in .*which has A, B"),
        ("A X B = Y", ["--certify", "se3"], 2, "--certify se3 .*not yet available"),
        ("A X B = Y", ["--noise-C", "0.1,0.5"], 2, "--noise-C` to name a stream"),
        ("A X B = Y", ["--init", "dq"], 2, "initializer of 'A X B = Y'"),
        ("A X B = Y", ["--objective", "frobenius"], 2, "--objective ml"),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path, capsys, equation, extra, code, match):
    _, _, path = _write(tmp_path, "A X B = Y")
    assert main(["calibrate", str(path), "--chain", equation, *extra]) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("axbycz: error: ")
    assert re.search(match, err), err


def test_too_few_measurements_undetermined(tmp_path, capsys):
    _, _, path = _write(tmp_path, "A X B Y = Z C W D", n=12)
    assert main(["calibrate", str(path), "--chain", "A X B Y = Z C W D"]) == 4
    err = capsys.readouterr().err
    assert err.startswith("axbycz: error: ") and "at least 18 measurements" in err


@pytest.mark.parametrize(
    "argv, what",
    [
        (["report", "nao", "--target", "0,0,100", "--out", "{tmp}/rep"], "HTML report"),
        (["plot", "nao", "--out", "{tmp}/p.png"], "plot of the cell"),
        (["repair", "nao", "--out", "{tmp}/r.csv"], "repair search"),
        (["posterior", "nao"], "posterior"),
        (["validate", "nao"], "coverage validation"),
        (["simulate", "--out", "{tmp}/s.csv"], "simulating"),
    ],
)
def test_commands_that_serve_the_default_chain_refuse_another(tmp_path, capsys, argv, what):
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main([*argv, "--chain", "A X B = Y"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and what in err and "not yet available for this chain" in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_dual_robot_file_through_the_engine_as_the_default_path(tmp_path, capsys):
    # a second route: A X B Z^-1 = Y C (the same chain, written with an inverse) on the engine,
    # from the same CSV read as streams, against the default pipeline, both at the given B noise
    sim = simulate(n=30, m=10, noise=B_ONLY, rng=6)
    path = save(sim.data, tmp_path / "d.csv")
    noise = ["--noise-B", "0.2,0.5"]
    d = _json(capsys, path, *noise)
    c = _json(capsys, path, "--chain", "A X B Z^-1 = Y C", *noise)
    assert c["method"] == "linear+ml" and c["residuals"]["rows"]["n"] == d["residuals"]["rows"]["n"]
    np.testing.assert_allclose(c["X"], d["X"], atol=1e-7)
    np.testing.assert_allclose(c["Y"], d["Y"], atol=1e-7)
    np.testing.assert_allclose(c["Z"], d["Z"], atol=1e-7)  # the factor is Z^-1, the unknown Z


def test_default_chain_output_unchanged(tmp_path, capsys):
    sim = simulate(n=20, m=10, noise=Noise(), rng=5)
    path = save(sim.data, tmp_path / "sim.csv")
    outs = []
    for extra in ([], ["--chain", "A X B = Y C Z"], ["--chain", "AXB=YCZ"]):
        assert main(["calibrate", str(path), *extra]) == 0
        outs.append(
            [ln for ln in capsys.readouterr().out.splitlines() if not ln.startswith("time")]
        )
    assert outs[0] == outs[1] == outs[2]
    js = [_json(capsys, path, *extra) for extra in ([], ["--chain", "A X B = Y C Z"])]
    for k in ("X", "Y", "Z", "verdict", "residuals"):
        assert js[0][k] == js[1][k]


def test_plan_for_a_chain_predicts_the_calibration_it_plans(tmp_path, capsys):
    # the planned design's standard errors against those calibrate --chain reports on data
    # measured at the chosen poses (the refiner's own information at the estimate: a second
    # route), the certified bound below the design, the design better than random subsets
    rng = np.random.default_rng(7)
    chain, U, streams = simulate_chain("A X B = Y", 80, rng)
    save_streams(ChainData({"A": streams["A"]}), tmp_path / "pool.csv")
    prior = {"X": U[0].tolist(), "Y": U[1].tolist()}
    (tmp_path / "prior.json").write_text(json.dumps(prior))
    argv = ["plan", str(tmp_path / "pool.csv"), "--chain", "A X B = Y", "--n", "12"]
    argv += ["--prior", str(tmp_path / "prior.json"), "--noise-B", "0.1,0.5", "--criterion", "a"]
    assert main([*argv, "--json", "--out", str(tmp_path / "chosen.csv"), "--random", "30"]) == 0
    out = json.loads(capsys.readouterr().out)
    p = out["predicted"]
    assert p["bound"] <= p["criterion"] * (1 + 1e-9) and p["criterion"] < out["random"]["criterion"]
    chosen = load_streams(tmp_path / "chosen.csv")
    np.testing.assert_allclose(chosen["A"], streams["A"][out["selected"]], atol=1e-14)
    B = streams["B"][out["selected"]]  # noise-free, at the prior
    save_streams(ChainData({"A": chosen["A"], "B": B}), tmp_path / "measured.npz")
    est = _json(capsys, tmp_path / "measured.npz", "--chain", "A X B = Y", "--noise-B", "0.1,0.5")
    for u in "XY":
        for part in ("rotation_deg", "translation_mm"):
            assert p["standard_errors"][u][part] == pytest.approx(
                est["standard_errors"][u][part], rel=1e-6
            )
    assert main([*argv[:-2], "--criterion", "target"]) == 2
    assert "target criterion" in capsys.readouterr().err
    assert main(argv[:8] + ["--criterion", "a"]) == 2  # --prior without the measured noise
    assert "--noise-B" in capsys.readouterr().err


def test_methods_per_chain_and_no_refine(tmp_path, capsys):
    assert main(["methods", "--chain", "A X = Y B"]) == 0
    names = [ln.split()[0] for ln in capsys.readouterr().out.splitlines() if not ln[0].isspace()]
    assert "linear" in names and "dq" not in names
    assert main(["methods"]) == 0  # every initializer, as before --chain
    assert {"linear", "dq"} <= {ln.split()[0] for ln in capsys.readouterr().out.splitlines()}
    chain, U, path = _write(tmp_path, "A X = Y B", noise=False)
    out = _json(capsys, path, "--chain", "A X = Y B", "--no-refine")
    first = relax.calibrate(load_streams(path), chain="A X = Y B", refine=False).method
    assert out["method"] == first and out["covariance"] is None and out["verdict"] == "ok"
    assert np.abs(np.array(out["X"]) - U[0]).max() <= 1e-9


def test_given_noise_of_any_stream(tmp_path, capsys):
    chain, U, path = _write(tmp_path, "A X B Y = Z C W D", n=40)
    # at the simulated B noise (1e-3 rad, 0.5 mm per axis) the whitened residuals are chi_6's
    out = _json(
        capsys,
        path,
        "--chain",
        "A X B Y = Z C W D",
        "--noise",
        "B=0.0572958,0.5",
        "--noise",
        "D=0.001,0.001",
    )
    noise = out["diagnostics"]["noise"]
    assert noise["estimated"] == [] and noise["scales"]["D"] == pytest.approx(
        [1.745e-5, 1e-6], rel=1e-3
    )
    assert 1.8 < out["diagnostics"]["consistency"]["median_whitened"] < 2.9
    assert main(["calibrate", str(path), "--chain", "A X B = Y", "--noise", "D=1,1"]) == 2
    assert "a stream of 'A X B = Y'" in capsys.readouterr().err
    assert main(["calibrate", str(path), "--noise", "B=1,1"]) == 2  # the default chain's path
    assert "only with another `--chain`" in capsys.readouterr().err


def test_convert_a_chain_from_per_stream_files(tmp_path, capsys):
    # A as stacked 4x4 text, B inverted as poses (x y z qx qy qz qw), both in millimetres
    # (--units is every file's): converted back to the streams written
    from scipy.spatial.transform import Rotation

    chain, U, path = _write(tmp_path, "A X B = Y")
    data = load_streams(path)
    A = data["A"].copy()
    A[:, :3, 3] *= 1e3
    np.savetxt(tmp_path / "A.txt", A.reshape(-1, 4), fmt="%.17g")
    Bi = np.linalg.inv(data["B"])
    q = Rotation.from_matrix(Bi[:, :3, :3]).as_quat()  # scalar last
    np.savetxt(tmp_path / "B.txt", np.hstack([1e3 * Bi[:, :3, 3], q]), fmt="%.17g")
    out = tmp_path / "conv.npz"
    argv = ["convert", "--chain", "A X B = Y", "--A", str(tmp_path / "A.txt")]
    argv += ["--stream", f"B={tmp_path / 'B.txt'}", "--invert", "B", "--units", "mm"]
    assert main([*argv, "--out", str(out)]) == 0
    assert "30 measurements of A, B" in capsys.readouterr().out
    back = load_streams(out)
    for s in "AB":
        np.testing.assert_allclose(back[s], data[s], atol=1e-12)
    assert main([*argv, "--out", str(out)]) == 2  # nothing overwritten without --force
    assert "Refusing to overwrite" in capsys.readouterr().err
    assert main(argv[:5] + ["--out", str(tmp_path / "x.csv")]) == 2
    assert "missing B" in capsys.readouterr().err
    assert main([*argv, "--group", "hand_eye", "--out", str(tmp_path / "y.csv")]) == 2
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "y.csv").exists()


def test_check_a_chain_finds_an_inverted_stream(tmp_path, capsys):
    chain, U, path = _write(tmp_path, "A X = Y B", seed=8)
    assert main(["check", str(path), "--chain", "A X = Y B", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["verdict"] == "ok" and len(out["conventions"]) == 3  # A, B, both inverted
    data = load_streams(path)
    flipped = save_streams(
        ChainData({"A": np.linalg.inv(data["A"]), "B": data["B"]}), tmp_path / "flipped.npz"
    )
    assert main(["check", str(flipped), "--chain", "A X = Y B"]) == 3
    text = capsys.readouterr().out
    assert "much better with inverted A" in text and "verdict: inconsistent" in text
    # A^-1 X' = Y' B^-1 is A X = Y B with X and Y exchanged: said, not decided
    assert "(inverted B fits as well" in text
    # calibrate agrees on the verdict (the same fit)
    assert main(["calibrate", str(flipped), "--chain", "A X = Y B"]) == 3
