"""Scenarios, robots and the ``axbycz study`` command."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from relax import calibrate, pose_errors
from relax.se3 import inverse_transform
from relax.so3 import rotation_angle
from studies import cli
from studies.catalog._trials import method_trial
from studies.commands import study as study_cmd
from studies.robots import panda
from studies.scenarios import (
    _PRINTED_32,
    EXPERIMENT_TRUTH,
    WU2016_NOISE,
    draw,
    in_view,
    restore_signs,
)

AXBYCZ = [
    sys.executable,
    "-c",
    "import sys; from studies.cli import main; sys.exit(main(sys.argv[1:]))",
]


# --- the 3.2 truths -----------------------------------------------------------------------------


def test_restored_truths_are_proper_rotations_with_the_printed_magnitudes():
    """Private kernel: ``_PRINTED_32``, the section 3.2 truths as the paper prints them."""
    for (mags, t), T in zip(_PRINTED_32.values(), EXPERIMENT_TRUTH):
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(np.abs(R).ravel(), mags, atol=3e-4)  # printed to 4 decimals
        np.testing.assert_array_equal(T[:3, 3], t)


def test_restore_signs_recovers_a_rotation_up_to_the_stated_ambiguity():
    rng = np.random.default_rng(1)
    for _ in range(5):
        R = Rotation.random(random_state=rng).as_matrix()
        if np.abs(R).min() < 0.02:
            continue  # near-zero entries make the sign of that entry free
        S = restore_signs(np.round(np.abs(R), 4))
        assert np.linalg.det(S) == pytest.approx(1.0)
        assert np.abs(np.abs(S) - np.abs(R)).max() < 1e-3
        # orthonormality fixes signs only up to row and column flips, S = D1 R D2: the sign ratio
        # is rank one
        M = np.sign(S) * np.sign(R)
        np.testing.assert_array_equal(M, np.outer(M[:, 0], M[0, :]) * M[0, 0])
    with pytest.raises(ValueError, match="rotation"):
        restore_signs(np.ones(9))


# --- robots ----------------------------------------------------------------------------------


def _mdh(a, d, alpha, theta):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("x", alpha).as_matrix()
    Tx = np.eye(4)
    Tx[0, 3] = a
    Rz = np.eye(4)
    Rz[:3, :3] = Rotation.from_euler("z", theta).as_matrix()
    Tz = np.eye(4)
    Tz[2, 3] = d
    return T @ Tx @ Rz @ Tz


def test_panda_kinematics_match_an_explicit_craig_chain_and_the_published_home_pose():
    p = panda()
    # Franka's documentation: at q = 0 the flange is at (0.088, 0, 0.926) m, pointing down
    T0 = p.fkine(np.zeros(7))
    np.testing.assert_allclose(T0[:3, 3], [0.088, 0.0, 0.926], atol=1e-12)
    np.testing.assert_allclose(T0[:3, 2], [0, 0, -1], atol=1e-12)
    rng = np.random.default_rng(0)
    q = p.random_configurations(4, rng)
    for qi, Ti in zip(q, p.fkine(q)):
        T = np.eye(4)
        for k in range(7):
            T = T @ _mdh(p.a[k], p.d[k], p.alpha[k], qi[k])
        T = T @ _mdh(0, 0.107, 0, 0)
        np.testing.assert_allclose(Ti, T, atol=1e-12)


# --- scenarios ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name,noise", [("paper31", 0.0), ("wu2016", "small"), ("experiment32", 0.0)]
)
def test_scenarios_are_consistent_and_noise_free_ones_are_recovered_exactly(name, noise):
    d = draw(name, 30, noise, 0)
    assert d.data.n == 30 and d.data.has_hand_eye and d.truth is not None
    X, Y, Z = d.truth
    P = inverse_transform(d.test.A @ X) @ Y @ d.test.C @ Z
    E = inverse_transform(d.B_true) @ P
    if noise == 0.0:
        assert np.abs(E - np.eye(4)).max() < 1e-12
        est = calibrate(d.data, init="dq")
        for r, t in pose_errors(est, d.truth).values():
            assert r < 1e-8 and t < 1e-8


def test_wu2016_noise_levels_bound_each_perturbation():
    for level, lv in WU2016_NOISE.items():
        d = draw("wu2016", 10, level, 3)
        X, Y, Z = d.truth
        # B noise: angle of B_true^-1 B_measured <= max angle; translation offset <= max length
        D = inverse_transform(d.B_true) @ d.test.B
        assert rotation_angle(D[:, :3, :3]).max() <= lv["B"][0] + 1e-12
        assert (
            np.linalg.norm(d.test.B[:, :3, 3] - d.B_true[:, :3, 3], axis=1).max()
            <= lv["B"][1] + 1e-12
        )
    with pytest.raises(ValueError, match="noise"):
        draw("wu2016", 10, 1.0, 0)


def test_experiment32_keeps_the_tool_in_view_of_the_tracker():
    d = draw("experiment32", 100, 1.0, 5)
    assert in_view(d.B_true).all()
    he_B = (
        inverse_transform(d.data.A_he @ EXPERIMENT_TRUTH[0])
        @ EXPERIMENT_TRUTH[1]
        @ d.data.C_he
        @ EXPERIMENT_TRUTH[2]
    )
    assert in_view(he_B).mean() > 0.9  # noisy A, C: within the volume but for the margin
    depth = -d.B_true[:, 2, 3]
    assert depth.min() > 0.95 and depth.max() < 2.4


def test_nao_scenario_holds_out_disjoint_triples(nao):
    d = draw("nao", 0, 0, 0)
    assert d.data.n + d.test.n == 298 and d.truth is None and d.B_true is None

    def key(D):
        rows = np.concatenate([D.A, D.B, D.C], axis=1).reshape(D.n, -1).tobytes()
        return sorted(rows[i * 384 : (i + 1) * 384] for i in range(D.n))

    assert key(d.data) + key(d.test) != [] and sorted(key(d.data) + key(d.test)) == key(nao)


def test_method_trial_rows_crb_and_recorded_failures():
    """Private kernel: ``studies.catalog._trials.method_trial``, the trial the studies share."""
    base = {"scenario": "paper31-gaussian", "size": 30, "noise": 1.0, "trial": 0}
    row = method_trial({**base, "method": "dq+ml"}, np.random.default_rng(0))[0]
    assert row["ok"] and row["success"] and row["time_s"] > 0
    crb = method_trial({**base, "method": "crb"}, np.random.default_rng(0))[0]
    assert all(crb[f"{k}_rot_deg"] > 0 for k in "XYZ")
    # One draw of the ML estimate against the bound, every part. Each error e (3-vector) is
    # ~ N(0, S) for an efficient estimator, |e|^2 a weighted chi-square of mean tr S = crb^2;
    # above 1.54 its upper tail is at most chi-square(1)'s whatever the weights (Szekely and
    # Bakirov 2003), so P(|e| > 3.29 crb) <= 0.1 % per part. The squared errors of the ML with
    # estimated noise are up to 1.08x the bound at n = 40 (docs/noise-model.md): 1.1x allowed.
    # Measured on this draw: 0.79-1.81x the bound (Y's translation the largest).
    factor = np.sqrt(1.1 * chi2.ppf(0.999, 1))
    for k in "XYZ":
        for part in ("rot_deg", "trans_mm"):
            assert row[f"{k}_{part}"] < factor * crb[f"{k}_{part}"], (k, part)
    bad = method_trial(
        {**base, "scenario": "wu2016", "noise": "small", "method": "nope"}, np.random.default_rng(0)
    )[0]
    assert not bad["ok"] and "init" in bad["error"]


# --- the command --------------------------------------------------------------------------------


def test_study_list_shows_every_catalog_module(monkeypatch, tmp_path, capsys):
    pkg = tmp_path / "extra"
    pkg.mkdir()
    (pkg / "fake_study.py").write_text(
        "NAME = 'fake'\nHELP = 'a study added by someone else'\n"
        "def run(out, quick=False, seed=0, jobs=1):\n"
        "    (out / 'done.txt').write_text(str(quick))\n"
        "    return {'ok': True}\n"
    )
    (pkg / "broken_study.py").write_text("raise ImportError('half written')\n")
    (pkg / "dask_study.py").write_text(
        "NAME = 'fake-dask'\nHELP = 'takes a scheduler'\n"
        "def run(out, quick=False, seed=0, jobs=1, scheduler=None):\n"
        "    (out / 'scheduler.txt').write_text(f'{scheduler} {seed} {jobs}')\n    return {}\n"
    )
    from studies import catalog

    monkeypatch.setattr(catalog, "__path__", list(catalog.__path__) + [str(pkg)])
    assert cli.main(["study", "list"]) == 0
    out = capsys.readouterr().out
    for name in ("paper-fig2", "paper-fig4-5", "noise", "basin", "timing", "real", "fake"):
        assert name in out
    assert "broken_study" in out and "not available" in out
    assert cli.main(["study", "fake", "--quick", "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "fake" / "done.txt").read_text() == "True"
    assert (
        cli.main(["study", "fake", "--scheduler", "tcp://nowhere:1", "--out", str(tmp_path / "r")])
        == 2
    )
    assert "does not support --scheduler" in capsys.readouterr().err
    assert cli.main(["study", "nope"]) == 2
    assert (
        cli.main(
            [
                "study",
                "fake-dask",
                "--scheduler",
                "tcp://h:1",
                "--seed",
                "3",
                "--jobs",
                "2",
                "--out",
                str(tmp_path / "r"),
            ]
        )
        == 0
    )
    assert (tmp_path / "r" / "fake-dask" / "scheduler.txt").read_text() == "tcp://h:1 3 2"


@pytest.mark.slow
def test_paper_fig2_quick_writes_table_and_figure(tmp_path):
    # Every initializer through the installed command (a subprocess): what
    # test_paper_fig2_quick_on_dq checks in-process on dq, in the default run.
    # How long the study takes is the timing study's and the bench's to say, not a test's.
    res = subprocess.run(
        AXBYCZ + ["study", "paper-fig2", "--quick", "--jobs", "2", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    _check_paper_fig2(
        tmp_path,
        lambda argv: subprocess.run(AXBYCZ + argv, capture_output=True, timeout=120).returncode,
    )


def test_paper_fig2_quick_on_dq(tmp_path, monkeypatch):
    """The quick study through ``cli.main``, serial (the slow test runs two workers, as
    test_runner does), its initializers cut to ``dq``: trials and plots are alike for each, and
    the plots are four fifths of the time (a 2x3 box plot per initializer)."""
    from studies.catalog import _trials

    keep = {k: v for k, v in _trials.initializers().items() if k == "dq"}
    monkeypatch.setattr(_trials, "initializers", lambda: keep)
    assert cli.main(["study", "paper-fig2", "--quick", "--out", str(tmp_path)]) == 0
    df = _check_paper_fig2(tmp_path, cli.main)
    assert set(df["method"]) == {"dq", "dq+ml"} and df["ok"].all() and len(df) == 2 * 3 * 2


def _check_paper_fig2(tmp_path, main):
    """The quick paper-fig2 table and figures under ``tmp_path``; a second run resumes."""
    out = tmp_path / "paper-fig2"
    df = pd.read_csv(out / "table.csv")
    assert {"dq", "dq+ml"} <= set(df["method"]) and set(df["size"]) == {10, 40, 120}
    assert df.loc[df["method"].isin(["dq", "dq+ml"]), "ok"].all()
    assert (out / "table.parquet").exists() and (out / "fig2_dq.png").stat().st_size > 10_000
    assert (out / "fig2_summary.png").exists()
    # refinement helps at n = 120 (median over the quick trials) - the paper's claim, loosely
    big = df[df["size"] == 120].groupby("method")["x_mm"].median()
    assert big["dq+ml"] < big["dq"]
    # a second run resumes: nothing to compute, same table
    assert main(["study", "paper-fig2", "--quick", "--out", str(tmp_path)]) == 0
    pd.testing.assert_frame_equal(pd.read_csv(out / "table.csv"), df)
    return df


# paper-fig4-5 runs in the default suite through the study notebook; noise is the slowest
# quick study
@pytest.mark.parametrize(
    "name",
    [
        "basin",
        pytest.param("paper-fig4-5", marks=pytest.mark.slow),
        pytest.param("noise", marks=pytest.mark.slow),
    ],
)
def test_other_studies_quick(tmp_path, name):
    found, _ = study_cmd.discover()
    summary = study_cmd.run_one(found[name], tmp_path / name, quick=True, jobs=1)
    for f in summary["figures"]:
        assert (tmp_path / name / f.split("/")[-1]).exists()
    df = pd.read_csv(tmp_path / name / "table.csv")
    # Every row: a method that raises on these scenarios is a bug, not a result to average away.
    assert len(df) and df["ok"].all(), df.loc[~df["ok"], ["method", "error"]].to_string()
    if name == "basin":
        # From every initializer and from the truth moved by 5 deg / 5 cm, the refiner reaches the
        # optimum on each quick draw (n = 40, Table 2 noise: the converged errors are ~100x below
        # the success threshold, so a miss is a start outside the basin, not noise).
        r = summary["success rate"]
        starts = [m for m in r if not m.startswith("truth@")] + ["truth@5+ml"]
        assert len(starts) >= 5 and all(r[m] == 1.0 for m in starts), r


def test_wu2016_noise_model_is_the_covariance_of_wus_noise():
    """Private kernel: ``_wu_noise``, Wu et al.'s (2016) perturbation of a pose."""
    from relax.se3 import log_se3
    from studies.scenarios import _wu_noise, wu2016_noise_model

    rng = np.random.default_rng(0)
    for level in ("small", "big"):
        xi = log_se3(
            _wu_noise(np.repeat(np.eye(4)[None], 100_000, axis=0), WU2016_NOISE[level]["B"], rng)
        )
        model = wu2016_noise_model(level).B
        # 100000 draws per axis: the sample standard deviation is within 1 % of the true one
        np.testing.assert_allclose(xi[:, :3].std(axis=0), model[0], rtol=0.01)
        np.testing.assert_allclose(xi[:, 3:].std(axis=0), model[1], rtol=0.01)
        np.testing.assert_allclose(xi.mean(axis=0), 0, atol=0.01 * max(model))


def test_more_measurements_tighten_the_bound():
    """Private kernel: ``method_trial``'s bound with and without the hand-eye measurements."""
    base = {"scenario": "paper31-gaussian", "size": 20, "noise": 1.0, "trial": 0}
    joint = method_trial({**base, "method": "crb"}, np.random.default_rng(1))[0]
    both = method_trial({**base, "method": "crb-all"}, np.random.default_rng(1))[0]
    for k in "XYZ":
        assert both[f"{k}_rot_deg"] <= joint[f"{k}_rot_deg"] + 1e-12
        assert both[f"{k}_trans_mm"] <= joint[f"{k}_trans_mm"] + 1e-12
