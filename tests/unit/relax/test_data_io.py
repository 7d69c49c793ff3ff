"""Data model validation and the CSV / npz / NAO readers."""

import csv
import warnings

import numpy as np
import pytest

from relax.data import CalibrationData
from relax.io import load, save
from relax.se3 import exp_se3
from relax.validation import ReorthonormalisedWarning, check_transforms


@pytest.fixture
def triples():
    rng = np.random.default_rng(5)
    return [exp_se3(rng.standard_normal((6, 6))) for _ in range(3)]


def test_shape_errors_name_the_argument(triples):
    A, B, C = triples
    with pytest.raises(ValueError, match=r"Expected `A` to have shape \(n, 4, 4\), got \(3, 4\)"):
        CalibrationData(A[0, :3], B, C)
    with pytest.raises(ValueError, match=r"`C` to hold 6 transforms .* got 5"):
        CalibrationData(A, B, C[:5])
    with pytest.raises(ValueError, match="numeric array"):
        CalibrationData("nonsense", B, C)


def test_nan_bottom_row_and_rotation_errors_name_the_index(triples):
    A, B, C = triples
    bad = B.copy()
    bad[3, 0, 1] = np.nan
    with pytest.raises(ValueError, match=r"`B\[3\]` contains nan"):
        CalibrationData(A, bad, C)
    bad = C.copy()
    bad[2, 3, 0] = 0.5
    with pytest.raises(ValueError, match=r"bottom row of `C\[2\]`"):
        CalibrationData(A, B, bad)
    bad = A.copy()
    bad[4, :3, :3] *= 1.01
    with pytest.raises(ValueError, match=r"rotation of `A\[4\]` to be orthonormal"):
        CalibrationData(bad, B, C)
    bad = A.copy()
    bad[1, :3, 0] *= -1  # a reflection
    with pytest.raises(ValueError, match=r"`A\[1\]`.*det"):
        CalibrationData(bad, B, C)


def test_small_deviation_is_reorthonormalised_with_warning_and_input_untouched(triples):
    A, B, C = triples
    A_in = A.copy()
    A_in[0, :3, :3] += 1e-6
    keep = A_in.copy()
    with pytest.warns(ReorthonormalisedWarning, match="1 rotation"):
        d = CalibrationData(A_in, B, C)
    np.testing.assert_array_equal(A_in, keep)  # the caller's array is not modified
    R = d.A[0, :3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_transforms(A, "A")  # exact rotations: no warning
    assert not d.A.flags.writeable


def test_hand_eye_group_must_be_complete(triples):
    A, B, C = triples
    with pytest.raises(ValueError, match="all of `A_he`, `B_he`, `C_he`"):
        CalibrationData(A, B, C, A_he=A)


@pytest.mark.parametrize(
    "suffix,layout", [(".csv", "quaternion"), (".csv", "matrix"), (".npz", None)]
)
def test_round_trip(tmp_path, triples, suffix, layout):
    A, B, C = triples
    d = CalibrationData(
        A, B, C, A_he=A[:4], B_he=B[:4], C_he=C[:4], he_group=np.array([0, 0, 1, 1])
    )
    path = tmp_path / f"d{suffix}"
    if layout == "matrix":
        from relax.io import save_csv

        save_csv(d, path, layout="matrix")
    else:
        save(d, path)
    e = load(path)
    for k in ("A", "B", "C", "A_he", "B_he", "C_he"):
        np.testing.assert_allclose(getattr(e, k), getattr(d, k), atol=1e-15)
    np.testing.assert_array_equal(e.he_group, d.he_group)


def test_save_refuses_to_overwrite(tmp_path, triples):
    d = CalibrationData(*triples)
    path = save(d, tmp_path / "d.npz")
    with pytest.raises(ValueError, match="Refusing to overwrite"):
        save(d, path)


def _write(path, rows):
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)


def test_csv_errors_are_readable(tmp_path, triples):
    d = CalibrationData(*triples)
    good = tmp_path / "good.csv"
    save(d, good)
    rows = list(csv.reader(open(good)))
    bad = tmp_path / "bad.csv"
    _write(bad, [rows[0]] + [rows[1][:-1]])
    with pytest.raises(ValueError, match="Expected 22 fields in row 2"):
        load(bad)
    r = list(rows[1])
    r[5] = "abc"
    _write(bad, [rows[0], r])
    with pytest.raises(ValueError, match="Expected a number for `A_qx` in row 2"):
        load(bad)
    _write(bad, [[h.replace("B_", "Q_") for h in rows[0]]] + rows[1:])
    with pytest.raises(ValueError, match="missing e.g. B_tx"):
        load(bad)
    r = list(rows[1])
    r[4] = "2.0"
    _write(bad, [rows[0], r])
    with pytest.raises(ValueError, match="unit quaternions in `A_q"):
        load(bad)
    bad.write_text("")
    with pytest.raises(ValueError, match="header"):
        load(bad)
    txt = tmp_path / "x.txt"
    txt.write_text(good.read_text())
    with pytest.raises(ValueError, match=r"\.csv or \.npz"):
        load(txt)


def test_nao_loader(nao):
    d = nao
    assert d.n == 298 and d.A_he.shape == (149, 4, 4)
    assert np.bincount(d.he_group).tolist() == [49, 50, 50]
    # Within a held-still group the head pose A barely moves (millimetres).
    for g in range(3):
        Ag = d.A_he[d.he_group == g]
        assert np.abs(Ag[:, :3, 3] - Ag[0, :3, 3]).max() < 5e-3


def test_split_is_seeded_and_disjoint(nao):
    d = nao
    a, b = d.split(0.5, rng=1)
    a2, _ = d.split(0.5, rng=1)
    assert a.n + b.n == d.n and a.n == 149
    np.testing.assert_array_equal(a.A, a2.A)
    assert not np.any(np.all(np.isclose(a.A[:, None], b.A[None]), axis=(2, 3)))
