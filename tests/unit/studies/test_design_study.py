"""``axbycz study design``: its table is consistent with its own claims, and the issue's targets.

The targets (600 candidates, N = 20, target 150 mm along the marker's z, B noise 0.1 deg /
0.25 mm): planned RMS tip error <= 0.6x the median random 20-subset at +-20 deg and <= 0.7x at
+-45 deg; random subsets need >= 2 x 20 poses to match the planned 20; the relaxation's bound
below every design; realised within 15 % of predicted (>= 40 noisy draws, the slow test).
"""

import csv

import numpy as np
import pytest

from studies.catalog import design as study
from studies.pools import restricted_pool
from uncertainty import design

GOALS = {20.0: 0.6, 45.0: 0.7}


def test_design_study_quick(tmp_path):
    summary = study.run(tmp_path, quick=True, seed=0)
    assert (tmp_path / "design.png").stat().st_size > 10_000
    rows = list(csv.DictReader(open(tmp_path / "summary.csv")))
    assert len(rows) == 2 * 3
    for r in rows:  # the relaxation bounds every design; planning beats the median random subset
        assert float(r["bound_rms_mm"]) <= float(r["planned_rms_mm"])
        assert float(r["planned_rms_mm"]) < float(r["random_rms_mm"])
    readings = list(csv.DictReader(open(tmp_path / "readings.csv")))
    assert {(r["rotations"], r["view_filter"]) for r in readings} == {
        (a, v) for a in ("angle", "axes") for v in ("in view", "none")
    }
    for deg in ("20", "45"):  # the default reading's row is the grid's pool at N = 20
        grid = next(r for r in rows if r["rotation_deg"] == deg and r["n"] == "20")
        same = next(
            r
            for r in readings
            if (r["rotation_deg"], r["rotations"], r["view_filter"]) == (deg, "angle", "in view")
        )
        assert same["planned_rms_mm"] == grid["planned_rms_mm"]
    for deg, goal in GOALS.items():
        # The issue's targets hold on the quick pool too (200 candidates; measured ratio 0.554
        # and 0.577, random N 51.5 and 51.8): the 600-candidate check is slow-only.
        s = summary[f"{deg:g}deg"]
        assert s["bound_below_design"] and s["ratio_planned_random_n20"] <= goal
        assert s["random_n_for_planned_20"] >= 40 and 0 <= s["rounding_gap_n20"] < 0.05
    for deg in (20.0, 45.0):  # the planned 20's realised RMS against its Cramér–Rao spread
        lo, hi = _realised_ratio_interval(200, deg, draws=5)
        assert lo < summary[f"{deg:g}deg"]["realised_over_predicted_planned"] < hi, (lo, hi)


def _realised_ratio_interval(n_pool, deg, draws, level=0.999):
    """Where realised / predicted RMS of the planned N = 20 lies for an efficient estimator.

    The tip's mean squared error of one draw is ``sum_k mu_k z_k^2``, mu the eigenvalues of
    ``F I^-1 F^T`` (the target criterion at the design's information I, mean ``sum mu``), so the
    ratio over ``draws`` draws is ``sqrt(mean_d sum_k mu_k z_dk^2 / sum mu)``: its central
    ``level`` interval by Monte Carlo (10^5 replicates). At the quick size (200 candidates, 5
    draws) three directions dominate (effective degrees of freedom 3.7 at +-20 deg): 0.53-1.57.
    """
    con, crit, _ = study._setup(restricted_pool(n_pool, deg, 0.15, rng=0))
    d, _ = study._planned(con, crit, 20)
    mu = np.clip(np.linalg.eigvalsh(crit.F @ np.linalg.inv(d.info) @ crit.F.T), 0, None)
    z2 = np.random.default_rng(0).standard_normal((100_000, draws, len(mu))) ** 2
    ratio = np.sqrt((z2 @ mu).mean(axis=1) / mu.sum())
    return np.quantile(ratio, [(1 - level) / 2, (1 + level) / 2])


@pytest.mark.slow
@pytest.mark.parametrize("deg", sorted(GOALS))
def test_planning_reaches_the_issue_targets_on_600_candidates(deg):
    """The predicted figures of the study at full size (the full study adds the noisy draws;
    test_design_study_quick checks the same targets on 200 candidates in the default run)."""
    con, crit, _ = study._setup(restricted_pool(600, deg, 0.15, rng=0))
    d, figures = study._planned(con, crit, 20)
    random = design.random_figures(con, 20, crit, subsets=100, rng=0)["target_rms_mm"]
    assert figures["planned_rms_mm"] <= GOALS[deg] * random
    assert (
        study._n_to_match(study._random_curve(con, crit, 100, 0), figures["planned_rms_mm"]) >= 40
    )
    assert d.bound <= d.value and 0 <= d.gap < 0.05


@pytest.mark.slow
def test_design_study_full_meets_the_issue_targets(tmp_path):
    summary = study.run(tmp_path, quick=False, seed=0)
    for deg, goal in GOALS.items():
        s = summary[f"{deg:g}deg"]
        assert s["ratio_planned_random_n20"] <= goal
        assert s["random_n_for_planned_20"] >= 40
        assert s["bound_below_design"]
        assert abs(s["realised_over_predicted_planned"] - 1) <= 0.15
        assert abs(s["realised_over_predicted_random"] - 1) <= 0.15
    rows = list(csv.DictReader(open(tmp_path / "summary.csv")))
    assert all(np.isfinite(float(r["rounding_gap"])) for r in rows)
