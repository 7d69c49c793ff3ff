"""``axbycz study coverage``: the quick study end to end."""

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
