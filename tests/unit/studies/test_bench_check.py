"""The check/calibrate benchmark (studies.bench.check) runs and prints its ratios."""

import pytest

from studies.bench import check as bench


@pytest.mark.slow  # 8 timed calls of calibrate and check (about 15 s on a loaded machine)
def test_bench_check_prints_one_row_per_size(capsys):
    bench.main(["--sizes", "10", "--kinds", "joint", "--quick"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].split()[:5] == ["kind", "n", "calibrate", "check", "ratio"]
    row = lines[1].split()
    assert row[:2] == ["joint", "10"]
    cal, chk, ratio = (float(v) for v in row[2:5])
    assert cal > 0 and chk > 0 and ratio == pytest.approx(chk / cal, rel=0.01)


def test_bench_check_outlier_sets_are_refused_by_calibrate():
    """The ``outliers`` kind is what the module says: data that no X, Y, Z fits as given."""
    from relax.quality import check_data

    rep = check_data(bench.data_set("outliers", 40), "auto")
    assert rep.verdict.verdict == "inconsistent"
    assert len(bench.data_set("joint", 10).A) == 10


def test_bench_check_refuses_unknown_kinds():
    with pytest.raises(SystemExit):
        bench.main(["--kinds", "joint,nope"])
