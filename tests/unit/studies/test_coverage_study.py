"""``axbycz study coverage``: the quick study end to end."""

import numpy as np
import pytest

from studies.catalog import coverage as study
from uncertainty.coverage import binomial_bounds


@pytest.mark.slow
def test_coverage_study_quick(tmp_path):
    summary = study.run(tmp_path, quick=True, seed=0)
    assert (tmp_path / "coverage.png").stat().st_size > 10_000
    rows = (tmp_path / "coverage.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 19
    lo, hi = binomial_bounds(100)
    assert lo <= summary["laplace"]["min_rate"] and summary["laplace"]["max_rate"] <= hi


def test_robot_noise_scenarios_table_and_figure(tmp_path):
    """The robot-noise part: every scenario and part in the table, rates in [0, 1]; the
    Student-t draws are t(4) scaled to the level as standard deviation (by 1/sqrt(2)), checked
    by their quartiles against scipy's (the sample sd of t(4) has no finite variance itself;
    the quartiles of 60000 values each are within 2 %)."""
    import csv

    from scipy.stats import t as student_t

    from relax.se3 import log_se3
    from studies.catalog import _robot_coverage as rc
    from studies.simulate import perturb

    summary = rc.run(tmp_path, True, 0, 1, sets={"laplace": 2})
    assert set(summary) == set(rc.SCENARIOS)
    with open(tmp_path / "coverage_robots.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(rc.SCENARIOS) * len(rc.PARTS)
    assert all(0.0 <= float(r["coverage"]) <= 1.0 for r in rows)
    assert (tmp_path / "coverage_robots.png").stat().st_size > 0
    T = np.broadcast_to(np.eye(4), (20000, 4, 4))
    xi = log_se3(perturb(T, (0.01, 0.002), "student-t", np.random.default_rng(0)))
    q = np.quantile(xi.reshape(-1, 2, 3).transpose(1, 0, 2).reshape(2, -1), 0.75, axis=1)
    np.testing.assert_allclose(
        q, np.array([0.01, 0.002]) * student_t.ppf(0.75, 4) / np.sqrt(2), rtol=0.02
    )
