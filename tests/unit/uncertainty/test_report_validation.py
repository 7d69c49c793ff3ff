"""The report's validation and GUM sections (uncertainty.report_validation)."""

import numpy as np
import pytest

from relax.estimate import Estimate
from relax.noise import NoiseModel
from studies.simulate import B_ONLY, simulate
from uncertainty.budget import accuracy_budget
from uncertainty.laplace import laplace_covariance
from uncertainty.posterior import Posterior
from uncertainty.report_validation import (
    MIN_PER_FOLD,
    gum_section,
    report_checks,
    validation_section,
)


def _posterior(data, truth):
    noise = NoiseModel(B=B_ONLY.B)
    est = Estimate(*truth, method="truth", diagnostics={"noise": {"estimated": False}})
    cov = laplace_covariance(data, est, noise)
    x = np.random.default_rng(0).multivariate_normal(np.zeros(18), cov, size=2000)
    return Posterior(
        estimate=est, samples=x, noise_samples=None, mean=x.mean(0), cov=cov, laplace=cov,
        tau=np.ones(18), acceptance=1.0, ess=2000, steps=1, walkers=1, burn=0, thin=1,
        converged=True, wall_time=0.0, mode="fixed", moves="none", noise=noise,
    )  # fmt: skip


@pytest.mark.parametrize("n", [3 * MIN_PER_FOLD - 1, 40])
def test_report_checks_validate_when_the_data_allow(n):
    sim = simulate(n, 20, B_ONLY, rng=n)
    post = _posterior(sim.data, sim.truth)
    budget = accuracy_budget(post, sim.data, [0.0, 0.0, 0.12], "T", rng=1)
    val, why, gum = report_checks(post, sim.data, budget, rng=2, trials=20_000)
    page = "".join(validation_section(val, why))
    assert "Residuals are not accuracy" in page
    if n < 3 * MIN_PER_FOLD:
        assert val is None and "too few" in why and why in page
        assert not any(r["source"] == "model misfit (validation)" for r in gum.rows)
    else:
        assert val.splits == 5 and "Validation verdict: rotation:" in page and "<img" in page
        assert any(r["source"] == "model misfit (validation)" for r in gum.rows)
    assert gum.pose == budget.worst_pose
    html = "".join(gum_section(gum))
    assert "JCGM 101 Monte Carlo" in html and "ISO 9283" in html and "Welch" in html


def test_a_failed_bound_is_explained_beside_the_data_verdict():
    """A validation whose rotation bound failed (its region made x2 too small) is labelled as
    the validation's verdict and says why it does not contradict the page's data verdict."""
    from dataclasses import replace

    from uncertainty.validate import validate

    sim = simulate(30, 20, B_ONLY, rng=5)
    val = validate(sim.data, 3, rng=0)
    held = "".join(validation_section(val))
    failed = replace(val, d2=val.d2 * np.array([4.0, 1.0]))
    assert failed.verdicts()[0] == "failed"
    page = "".join(validation_section(failed))
    assert "Validation verdict: rotation: the stated 95 % bound failed" in page
    assert "The verdict at the top judges the fit against plausible noise" in page
    assert ("The verdict at the top" in held) == ("failed" in val.verdicts())


def test_report_checks_pass_the_robot_and_tracker_terms_to_the_gum_budget():
    """report --robot-sd / --tracker-in-loop reach the GUM table, not only the accuracy budget."""
    sim = simulate(3 * MIN_PER_FOLD - 1, 20, B_ONLY, rng=6)  # too few to validate: fast
    post = _posterior(sim.data, sim.truth)
    sd = (np.deg2rad(0.05), 0.2e-3)
    budget = accuracy_budget(
        post, sim.data, [0.0, 0.0, 0.12], "T", rng=1, robot_sd=sd, tracker_in_loop=True
    )
    _, _, plain = report_checks(post, sim.data, budget, rng=2, trials=20_000)
    _, _, gum = report_checks(
        post, sim.data, budget, rng=2, trials=20_000, robot_sd=sd, tracker_in_loop=True
    )
    rows = {r["source"]: r for r in gum.rows}
    robot = rows["operation robot (C) noise at use"]
    assert robot["note"] == "from a data sheet"
    assert np.isclose(robot["u_translation_mm"], 0.2) and np.isclose(robot["u_rotation_deg"], 0.05)
    assert max(rows["tracker (B) noise at use"]["contribution_mm"]) > 0
    plain_rows = {r["source"]: r for r in plain.rows}
    assert max(plain_rows["tracker (B) noise at use"]["contribution_mm"]) == 0
    assert np.all(np.asarray(gum.u_c) > np.asarray(plain.u_c))


def test_gum_robot_term_is_the_accuracy_budgets_estimate():
    """With the robot's noise estimated (noise "ABC"), the GUM row uses the posterior's estimate
    of C's rotation noise, as the accuracy budget beside it does; it took the robot as exact."""
    sim = simulate(3 * MIN_PER_FOLD - 1, 20, B_ONLY, rng=6)  # too few to validate: fast
    fixed = _posterior(sim.data, sim.truth)
    rng = np.random.default_rng(3)
    # columns: B's rotation and translation scales, A's and C's rotation scales (rad, m)
    ns = np.abs(rng.normal([2e-3, 3e-4, 1e-4, 8e-4], 1e-5, size=(len(fixed.samples), 4)))
    # the refiner's record of the noise it estimated: B's scales (C's is the posterior's)
    record = {"estimated": True, **NoiseModel(B=B_ONLY.B).to_dict()}
    est = fixed.estimate.with_(diagnostics={"noise": record})
    fields = {**fixed.__dict__, "estimate": est, "mode": "components", "noise": None}
    post = Posterior(**{**fields, "noise_samples": ns})
    budget = accuracy_budget(post, sim.data, [0.0, 0.0, 0.12], "T", rng=1)
    _, _, gum = report_checks(post, sim.data, budget, rng=2, trials=20_000)
    robot = {r["source"]: r for r in gum.rows}["operation robot (C) noise at use"]
    assert robot["note"] == budget.robot_source and robot["note"].startswith("estimated")
    expected = np.rad2deg(np.median(ns[:, 3]))
    assert np.isclose(robot["u_rotation_deg"], expected) and robot["u_translation_mm"] == 0
    assert max(robot["contribution_mm"]) > 0 and budget.robot_95 > 0
