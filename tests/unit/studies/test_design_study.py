"""``axbycz study design --quick`` end to end: its table is consistent with its own claims."""

import csv

from studies.catalog import design as study


def test_design_study_quick(tmp_path):
    summary = study.run(tmp_path, quick=True, seed=0)
    assert (tmp_path / "design.png").stat().st_size > 10_000
    rows = list(csv.DictReader(open(tmp_path / "summary.csv")))
    assert len(rows) == 2 * 3
    for r in rows:  # the relaxation bounds every design; planning beats the median random subset
        assert float(r["bound_rms_mm"]) <= float(r["planned_rms_mm"])
        assert float(r["planned_rms_mm"]) < float(r["random_rms_mm"])
    for s in summary.values():
        assert s["bound_below_design"] and s["ratio_planned_random_n20"] < 1
        assert 0 < s["realised_over_predicted_planned"] < 2
