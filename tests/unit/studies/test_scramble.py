"""Scrambling utility, held-still simulation and the scramble study."""

import numpy as np
import pytest

from relax.residuals import predict_B
from studies.scramble import DEFAULT_STREAMS, scramble, scramble_index, simulate_held_still
from studies.simulate import Noise


def test_scramble_index_moves_exactly_the_fraction_within_groups():
    groups = np.repeat([0, 1, 2], [10, 20, 7])
    for fraction in (0.0, 0.1, 0.5, 1.0):
        perm = scramble_index(len(groups), fraction, rng=3, groups=groups)
        assert sorted(perm) == list(range(len(groups)))
        np.testing.assert_array_equal(groups[perm], groups)  # rows stay in their group
        for g, size in ((0, 10), (1, 20), (2, 7)):
            rows = np.flatnonzero(groups == g)
            k = int(round(fraction * size))
            assert np.sum(perm[rows] != rows) == (k if k >= 2 else 0)
    np.testing.assert_array_equal(scramble_index(30, 0.4, rng=5), scramble_index(30, 0.4, rng=5))
    with pytest.raises(ValueError, match=r"`fraction` in \[0, 1\]"):
        scramble_index(5, 1.5)
    with pytest.raises(ValueError, match=r"`groups` of shape \(5,\)"):
        scramble_index(5, 0.5, groups=[0, 1])


def test_simulated_groups_close_the_loop_and_hold_still():
    sim = simulate_held_still(m=12, groups=2, noise=Noise(), rng=0)
    d = sim.data
    X, Y, Z = sim.truth
    for kind in "ACB":
        pairs = d.held_still(kind)
        assert [g for g, *_ in pairs] == [0, 1]
        for _, A, B, C in pairs:
            np.testing.assert_allclose(predict_B(A, C, X, Y, Z), B, atol=1e-12)
            still = {"A": A, "B": B, "C": C}[kind]
            np.testing.assert_allclose(still, np.broadcast_to(still[0], still.shape), atol=1e-12)
    assert d.n == 3 * 2 * 12
    np.testing.assert_allclose(d.B, sim.B_true, atol=1e-12)
    np.testing.assert_array_equal(d.A[:24], d.A_he)  # the joint rows are the groups' rows, A first


def test_scramble_permutes_one_stream_per_part():
    d = simulate_held_still(m=20, groups=2, noise=Noise(), rng=1).data
    s = scramble(d, 0.5, rng=2)
    assert s.metadata["scrambled"]["fraction"] == 0.5
    assert DEFAULT_STREAMS == {"joint": "B", "A": "B", "C": "B", "B": "C"}
    for sfx, moved in (("", "B"), ("_he", "B"), ("_fc", "B"), ("_fb", "C")):
        for m in "ABC":
            a, b = getattr(d, m + sfx), getattr(s, m + sfx)
            if m == moved:
                changed = ~np.all(np.isclose(a, b), axis=(1, 2))
                if sfx:
                    # 10 of the 20 rows of each still pose (a B-fixed pose's joint rows share B)
                    assert changed.sum() == 20
                # the same rows, in another order
                np.testing.assert_allclose(
                    np.sort(a.reshape(len(a), -1), axis=0),
                    np.sort(b.reshape(len(b), -1), axis=0),
                    atol=0,
                )
            else:
                np.testing.assert_array_equal(a, b)
    two = simulate_held_still(m=20, groups=2, kinds=("A", "C"), noise=Noise(), rng=1).data
    moved = ~np.all(np.isclose(scramble(two, 0.5, rng=2).B, two.B), axis=(1, 2))
    assert moved.sum() == two.n // 2
    only = scramble(d, 1.0, rng=2, parts=("C",), streams={"C": "A"})
    assert not np.array_equal(only.A_fc, d.A_fc)
    np.testing.assert_array_equal(only.B, d.B)
    # a scrambled group no longer pairs its rows; scrambling the joint rows alone leaves it paired
    assert d.held_still_paired and not s.held_still_paired and not only.held_still_paired
    assert scramble(d, 0.5, rng=2, parts=("joint",)).held_still_paired
    with pytest.raises(ValueError, match="`parts` among"):
        scramble(d, 0.5, parts=("D",))


def test_study_quick_grid_writes_table_and_figures(tmp_path, monkeypatch):
    from studies.catalog import scramble as study

    monkeypatch.setattr(study, "QUICK", {"percent": (0, 100), "trials": 1})
    monkeypatch.setattr(study, "methods", lambda: ("prob1", "prob2", "dq"))
    summary = study.run(tmp_path, quick=True, progress=False)
    for name in ("table.csv", "summary.csv", "scramble.png", "scramble_xyz.png"):
        assert (tmp_path / name).stat().st_size > 0
    import pandas as pd

    med = pd.read_csv(tmp_path / "summary.csv").set_index(["scenario", "method", "size"])
    # correspondence-free: the same numbers at 0 % and 100 %; correspondence-based: broken at 100 %
    for sc, m in (("sim", "prob1"), ("sim", "prob2+ruan"), ("nao", "prob1")):
        np.testing.assert_allclose(
            med.loc[(sc, m, 100)].to_numpy(), med.loc[(sc, m, 0)].to_numpy(), rtol=1e-6
        )
    assert (
        med.loc[("sim", "dq", 100), "b_rotation_deg"]
        > 10 * med.loc[("sim", "dq", 0), "b_rotation_deg"]
    )
    assert (
        med.loc[("sim", "prob2+ruan", 100), "b_rotation_deg"]
        < med.loc[("sim", "dq", 100), "b_rotation_deg"]
    )
    assert summary["failed"] == 4  # prob2 and prob2+ruan on NAO: no B-fixed group, at 0 % and 100 %
    assert set(med.index.get_level_values("method")) == {
        "prob1",
        "prob1+ruan",
        "prob2",
        "prob2+ruan",
        "dq",
        "dq+ml",
    }
