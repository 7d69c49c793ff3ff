"""``studies.bench.calibrate`` (``axbycz bench``'s first table): timings beside the targets."""

from studies.bench import calibrate as bench
from studies.simulate import TABLE2, simulate


def test_the_table_says_which_targets_are_met():
    rows = [
        ("fast", (0.004, 0.003), 0.005),
        ("slow", (0.02, 0.019), 0.008),
        ("peer", (1.0, 1.0), None),
    ]
    lines = bench.format_rows(rows).splitlines()
    assert "LibC3P" in lines[0] and "3.7-7.7 ms" in lines[0]
    assert lines[2].split()[-1] == "yes" and lines[3].split()[-1] == "no"
    assert lines[2].split()[1:3] == ["4.0", "(3.0)"] and lines[4].split()[-1] == "-"


def test_each_call_gets_new_arrays_and_a_cpu_time():
    d = simulate(10, 5, TABLE2, rng=0).data
    copy = bench.fresh(d)
    assert copy.A is not d.A and copy.A_he is not d.A_he and (copy.A == d.A).all()
    med, low = bench.time_calibrate(d, reps=2)
    assert 0 < low <= med < 5.0
