"""Held-still groups in the data model (A, B, C fixed).

Their validation, subset and split, the CSV and npz round trips, and the NAO files.
"""

import csv

import numpy as np
import pytest

from relax.data import CalibrationData
from relax.io import load, save, save_csv
from relax.se3 import exp_se3


@pytest.fixture
def data():
    rng = np.random.default_rng(11)
    A, B, C = (exp_se3(rng.standard_normal((8, 6))) for _ in range(3))
    g = np.array([0, 0, 1, 1, 1])
    return CalibrationData(
        A,
        B,
        C,
        A_he=A[:3],
        B_he=B[:3],
        C_he=C[:3],
        A_fc=A[3:],
        B_fc=B[3:],
        C_fc=C[3:],
        fc_group=g,
        A_fb=A[:2],
        B_fb=B[:2],
        C_fb=C[:2],
    )


def _assert_same(e, d):
    for sfx in ("", "_he", "_fc", "_fb"):
        for m in "ABC":
            a, b = getattr(e, m + sfx), getattr(d, m + sfx)
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_allclose(a, b, atol=1e-15)
    for g in ("he_group", "fc_group", "fb_group"):
        a, b = getattr(e, g), getattr(d, g)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "suffix,layout", [(".csv", "quaternion"), (".csv", "matrix"), (".npz", None)]
)
def test_round_trip_of_all_held_still_groups(tmp_path, data, suffix, layout):
    path = tmp_path / f"d{suffix}"
    if layout == "matrix":
        save_csv(data, path, layout="matrix")
    else:
        save(data, path)
    _assert_same(load(path), data)


def test_csv_labels(tmp_path, data):
    path = save(data, tmp_path / "d.csv")
    labels = [r[0] for r in csv.reader(open(path))][1:]
    assert labels.count("joint") == 8 and labels.count("hand_eye") == 3
    assert (
        labels.count("fixed_C:0") == 2
        and labels.count("fixed_C:1") == 3
        and labels.count("fixed_B") == 2
    )
    # fixed_A is read as a synonym of hand_eye; unknown labels name the row
    rows = list(csv.reader(open(path)))
    rows[9][0] = "fixed_A"
    bad = tmp_path / "b.csv"
    with open(bad, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    np.testing.assert_allclose(load(bad).A_he, data.A_he, atol=1e-15)
    rows[9][0] = "fixed_D"
    with open(bad, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    with pytest.raises(ValueError, match=r"`group` in row 10 .* got 'fixed_D'"):
        load(bad)


def test_validation_names_the_group_arrays(data):
    A = data.A
    with pytest.raises(ValueError, match="all of `A_fc`, `B_fc`, `C_fc` for a C-fixed group"):
        CalibrationData(A, A, A, A_fc=A)
    with pytest.raises(ValueError, match=r"`C_fb` to hold 3 transforms"):
        CalibrationData(A, A, A, A_fb=A[:3], B_fb=A[:3], C_fb=A[:2])
    with pytest.raises(ValueError, match=r"`fc_group` to be integers of shape \(3,\)"):
        CalibrationData(A, A, A, A_fc=A[:3], B_fc=A[:3], C_fc=A[:3], fc_group=[0, 1])
    with pytest.raises(ValueError, match="Got `fb_group` without a B-fixed group"):
        CalibrationData(A, A, A, fb_group=[0])
    with pytest.raises(ValueError, match="`kind` to be one of"):
        data.held_still("D")


def test_subset_split_and_accessors_keep_the_groups(data):
    s = data.subset([0, 2, 4])
    assert s.n == 3 and s.has_hand_eye and s.has_fixed_C and s.has_fixed_B
    np.testing.assert_array_equal(s.A_fc, data.A_fc)
    a, b = data.split(0.5, rng=0)
    for part in (a, b):
        np.testing.assert_array_equal(part.B_fb, data.B_fb)
        np.testing.assert_array_equal(part.fc_group, data.fc_group)
    groups = data.held_still("C")
    assert [g for g, *_ in groups] == [0, 1] and [len(A) for _, A, _, _ in groups] == [2, 3]
    np.testing.assert_array_equal(groups[1][3], data.C_fc[2:])
    assert "fixed_C=5" in repr(data) and "fixed_B=2" in repr(data)
    assert CalibrationData(data.A, data.B, data.C).held_still("B") == []
    assert not data.B_fc.flags.writeable


def test_nao_loads_both_held_still_files(nao):
    d = nao
    assert d.A_fc.shape == (149, 4, 4) and np.bincount(d.fc_group).tolist() == [49, 50, 50]
    # the hand (C) barely moves within a C-fixed group, while the head (A) turns
    for _, A, _, C in d.held_still("C"):
        assert np.abs(C[:, :3, 3] - C[0, :3, 3]).max() < 2e-3
        assert np.abs(C[:, :3, :3] - C[0, :3, :3]).max() < 5e-3
        assert np.abs(A[:, :3, :3] - A[0, :3, :3]).max() > 0.05
    # the joint file is the fixA rows followed by the fixC rows
    np.testing.assert_allclose(d.A, np.concatenate([d.A_he, d.A_fc]), atol=1e-6)
