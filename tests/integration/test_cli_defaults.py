"""First contact: the commands with their defaults on joint-only, small and 8-digit files."""

import json

import numpy as np
import pytest

from relax.io import load_nao, save
from relax.residuals import tangent_residuals
from relax.se3 import inverse_transform, log_se3
from relax.units import m_to_mm, rad_to_deg
from studies.cli import main
from studies.commands._common import load_data
from studies.simulate import B_ONLY, simulate
from tests.unit.relax.test_file_precision import write_matrix_csv


@pytest.fixture(scope="module")
def joint_only(tmp_path_factory):
    sim = simulate(30, 0, B_ONLY, rng=21)
    return save(sim.data, tmp_path_factory.mktemp("j") / "joint.csv"), sim


@pytest.fixture(scope="module")
def ten_8digit(tmp_path_factory):
    """A consistent 10-measurement set, printed to 8 significant digits as C++ and MATLAB write."""
    sim = simulate(10, 0, B_ONLY, rng=22)
    d = sim.data
    path = tmp_path_factory.mktemp("t") / "ten.csv"
    return write_matrix_csv(d.A, d.B, d.C, path, lambda v: f"{v:.7e}"), sim


def _linearised_median_residuals(sim, draws=20_000):
    """Median B residuals (deg, mm) of a least-squares fit linearised at the truth.

    The residual of B-only noise xi (whitened by its per-axis sigma) is ``(I - H) xi``, H the
    projection on the whitened Jacobian's 18 columns (:func:`relax.residuals.tangent_residuals`
    at the noise-free B). Returns this draw's medians (its noise is ``log(B_true^-1 B)``) and
    the 0.05 % and 99.95 % quantiles (2, 2) of the medians over ``draws`` fresh noise draws.
    """
    d = sim.data
    _, J, _ = tangent_residuals(d.A, sim.B_true, d.C, *sim.truth)
    sigma = np.repeat(sim.noise.B, 3)
    Q, _ = np.linalg.qr((J / sigma[:, None]).reshape(-1, 18))

    def medians(xi):  # (..., 6 n) whitened noise -> (..., 2) median angle [deg], distance [mm]
        r = (xi - (xi @ Q) @ Q.T).reshape(*xi.shape[:-1], d.n, 6) * sigma
        return np.stack(
            [
                rad_to_deg(np.median(np.linalg.norm(r[..., :3], axis=-1), axis=-1)),
                m_to_mm(np.median(np.linalg.norm(r[..., 3:], axis=-1), axis=-1)),
            ],
            axis=-1,
        )

    this = medians((log_se3(inverse_transform(sim.B_true) @ d.B) / sigma).reshape(-1))
    fresh = medians(np.random.default_rng(0).standard_normal((draws, 6 * d.n)))
    return this, np.quantile(fresh, [0.0005, 0.9995], axis=0).T


def _ortho_warnings(err):
    return [line for line in err.splitlines() if "orthonormality" in line]


def test_default_pipeline_on_joint_only_data_is_the_sdp_optimum(joint_only, capsys):
    path, _ = joint_only
    assert main(["calibrate", str(path), "--json"]) == 0
    auto = json.loads(capsys.readouterr().out)
    assert main(["calibrate", str(path), "--init", "sdp", "--json"]) == 0
    sdp = json.loads(capsys.readouterr().out)
    for k in "XYZ":
        np.testing.assert_array_equal(auto[k], sdp[k])
    assert auto["diagnostics"]["init_choice"]["used"] == "sdp"
    assert main(["calibrate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "initializer sdp (auto: 'dq' needs a hand-eye group" in out


def test_posterior_and_report_run_with_defaults_on_joint_only_data(joint_only, tmp_path, capsys):
    path, _ = joint_only
    assert main(["posterior", str(path), "--max-steps", "800"]) == 0
    out = capsys.readouterr().out
    assert "estimate=sdp+ml" in out and "initializer sdp (auto:" in out
    rep = tmp_path / "rep"
    argv = ["report", str(path), "--target", "0,0,100", "--out", str(rep), "--max-steps", "800"]
    assert main(argv) == 0
    assert "initializer sdp (auto:" in capsys.readouterr().out
    html = (rep / "report.html").read_text()
    assert len(html) > 10_000 and "initializer sdp (auto:" in html


def test_robust_alone_is_consensus_huber(joint_only, capsys):
    path, _ = joint_only
    assert main(["calibrate", str(path), "--robust", "--json"]) == 0
    alone = json.loads(capsys.readouterr().out)
    assert main(["calibrate", str(path), "--robust", "consensus+huber", "--json"]) == 0
    named = json.loads(capsys.readouterr().out)
    # Bare before the file: FILE stays the positional, not a method name.
    assert main(["calibrate", "--json", "--robust", str(path)]) == 0
    before = json.loads(capsys.readouterr().out)
    assert alone["method"] == named["method"] == before["method"] == "consensus(sdp)+ml[huber]"
    for k in "XYZ":
        np.testing.assert_array_equal(alone[k], named[k])
        np.testing.assert_array_equal(alone[k], before[k])
    # A wrong method name is still refused by name, not taken for the file.
    with pytest.raises(SystemExit):
        main(["calibrate", "--robust", "hubr", str(path)])
    assert "argument --robust: invalid choice: 'hubr'" in capsys.readouterr().err


def test_ten_measurements_at_eight_digits_check_calibrate_posterior(ten_8digit, capsys):
    path, sim = ten_8digit
    assert main(["check", str(path), "--json"]) == 0
    cap = capsys.readouterr()
    rep = json.loads(cap.out)
    # The fit `calibrate` makes (no robust stage unless asked), and its verdict.
    assert (
        rep["verdict"] == "ok" and rep["init"] == "sdp" and rep["calibration"]["method"] == "sdp+ml"
    )
    # The median B residuals against the linearised least squares at the truth (independent of
    # the library's fit): this draw's noise projected off the 18 fitted directions gives
    # 0.2849 deg / 0.5881 mm, the fit 0.2848 / 0.5889 (0.05 %, 0.13 %); 2 % allows the
    # second-order terms, the Huber weights and the estimated noise ratio. Over noise draws the
    # medians lie in 0.149-0.463 deg, 0.238-0.935 mm (99.9 %; 0.290 deg, 0.550 mm typical).
    (ang, dist), spread = _linearised_median_residuals(sim)
    got = rep["calibration"]
    np.testing.assert_allclose(got["median_rotation_deg"], ang, rtol=0.02)
    np.testing.assert_allclose(got["median_translation_mm"], dist, rtol=0.02)
    assert spread[0, 0] < got["median_rotation_deg"] < spread[0, 1]
    assert spread[1, 0] < got["median_translation_mm"] < spread[1, 1]
    assert isinstance(rep["findings"], list)
    # A clean set: `axbycz repair`'s hypotheses change nothing.
    assert rep["repair"]["verdict"] == "nothing to repair" and rep["repair"]["changes"] == []
    errs = [cap.err]
    assert main(["calibrate", str(path), "--json"]) == 0
    cap = capsys.readouterr()
    errs.append(cap.err)
    est = json.loads(cap.out)
    sd = est["diagnostics"]["identifiability"]["predicted_sd"]
    for k, T in zip("XYZ", sim.truth):
        xi = log_se3(inverse_transform(T) @ np.array(est[k]))
        # Within 5 predicted standard deviations (worst direction) of the truth.
        assert rad_to_deg(np.linalg.norm(xi[:3])) < 5 * sd[k]["rotation_deg"][0] * np.sqrt(3)
        assert m_to_mm(np.linalg.norm(xi[3:])) < 5 * sd[k]["translation_mm"][0] * np.sqrt(3)
    assert main(["posterior", str(path), "--max-steps", "800", "--json"]) == 0
    cap = capsys.readouterr()
    errs.append(cap.err)
    post = json.loads(cap.out)
    assert post["diagnostics"]["acceptance_fraction"] > 0.1 and len(post["intervals_95"]) == 18
    for err in errs:  # 8 digits explain the deviations: at most one warning per argument
        lines = _ortho_warnings(err)
        assert all(sum(f"`{m}`" in line for line in lines) <= 1 for m in "ABC")


def test_below_the_minimum_the_cli_names_the_minimum_and_the_method(joint_only, tmp_path, capsys):
    _, sim = joint_only
    few = save(sim.data.subset(np.arange(2)), tmp_path / "two.csv")
    assert main(["calibrate", str(few)]) == 4  # the "undetermined" verdict's code
    err = capsys.readouterr().err
    assert err.startswith("axbycz: error:") and "'sdp' needs at least 3 joint measurements" in err
    nine = save(sim.data.subset(np.arange(9)), tmp_path / "nine.csv")
    assert main(["calibrate", str(nine), "--init", "kron"]) == 4
    assert "at least 10 joint measurements for init 'kron', got 9" in capsys.readouterr().err
    ten = save(sim.data.subset(np.arange(10)), tmp_path / "ten.csv")
    assert main(["check", str(ten), "--init", "kron"]) == 0  # consensus adapts its subsets
    assert "subset_size" not in capsys.readouterr().out


def test_a_folder_named_like_the_bundled_data_does_not_hide_it(tmp_path, monkeypatch):
    (tmp_path / "nao").mkdir()  # e.g. an earlier `axbycz report nao --out nao`
    monkeypatch.chdir(tmp_path)
    d = load_data("nao")
    ref = load_nao()
    assert d.n == ref.n == 298 and np.array_equal(d.A, ref.A)
