"""Orthonormality warnings at a file's own precision: once per argument, never again in re-fits."""

import csv
import warnings

import numpy as np
import pytest

from relax import ReorthonormalisedWarning, calibrate
from relax.io import load
from relax.validation import (
    ORTHO_WARN_TOL,
    orthonormality_deviation,
    precision_tolerance,
    significant_digits,
)
from studies.simulate import B_ONLY, simulate

FIELDS = [f"r{i}c{j}" for i in range(3) for j in range(4)]


def write_matrix_csv(A, B, C, path, fmt):
    """The matrix layout with every number printed by ``fmt`` (as a C++ or MATLAB tool would)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["group"] + [f"{m}_{f}" for m in "ABC" for f in FIELDS])
        for i in range(len(A)):
            row = ["joint"]
            for T in (A[i], B[i], C[i]):
                row += [fmt(v) for v in T[:3, :].ravel()]
            w.writerow(row)
    return path


@pytest.mark.parametrize(
    "text, digits",
    [("1.2345678e-01", 8), ("-0.12345678", 8), ("0.0012", 2), ("1.0000000", 8), ("0", 0)],
)
def test_significant_digits_as_printed(text, digits):
    assert significant_digits(text) == digits


def test_tolerance_bounds_the_rounding_of_printed_rotations():
    rng = np.random.default_rng(0)
    sim = simulate(200, 0, B_ONLY, rng=1)
    for d in (4, 6, 8, 10):
        R = np.array([[float(f"{v:.{d - 1}e}") for v in M.ravel()] for M in sim.data.B[:, :3, :3]])
        dev = orthonormality_deviation(R.reshape(-1, 3, 3))
        # The bound holds for every rounded rotation, and is not loose by more than ~10x.
        assert dev.max() <= precision_tolerance(digits=d) < 10 * dev.max() + ORTHO_WARN_TOL
    assert precision_tolerance(digits=17) == ORTHO_WARN_TOL
    assert 1e-7 < precision_tolerance(dtype=np.float32) < 1e-5
    assert precision_tolerance(dtype=np.float64) == ORTHO_WARN_TOL
    del rng


def test_an_eight_digit_file_loads_and_calibrates_without_orthonormality_warnings(tmp_path):
    sim = simulate(12, 0, B_ONLY, rng=4)
    d = sim.data
    path = write_matrix_csv(d.A, d.B, d.C, tmp_path / "eight.csv", lambda v: f"{v:.7e}")
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReorthonormalisedWarning)
        data = load(path)
        calibrate(data, robust="consensus+huber")
    assert orthonormality_deviation(data.B).max() < 1e-14
    np.testing.assert_allclose(data.B, sim.data.B, atol=5e-8)  # moved by no more than rounding


def test_deviations_beyond_the_precision_warn_once_per_argument_with_the_count(tmp_path):
    sim = simulate(12, 0, B_ONLY, rng=5)
    B = sim.data.B.copy()
    B[[2, 7], :3, :3] *= 1 + 2e-6  # off by 4e-6, far beyond what 17 digits explain
    path = write_matrix_csv(
        sim.data.A, B, sim.data.C, tmp_path / "full.csv", lambda v: repr(float(v))
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        data = load(path)
        calibrate(data, robust="consensus+huber")
        calibrate(data.subset(np.arange(6)))
    ortho = [str(w.message) for w in caught if issubclass(w.category, ReorthonormalisedWarning)]
    assert len(ortho) == 1 and ortho[0].startswith("2 rotation(s) of `B` deviate")


def test_float32_npz_is_explained_by_its_storage(tmp_path):
    sim = simulate(8, 0, B_ONLY, rng=6)
    d = sim.data
    np.savez(tmp_path / "f32.npz", A=d.A.astype(np.float32), B=d.B.astype(np.float32), C=d.C)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReorthonormalisedWarning)
        data = load(tmp_path / "f32.npz")
    assert orthonormality_deviation(data.A).max() < 1e-14
    A = d.A.copy()
    A[0, :3, :3] *= 1 + 1e-7  # float64 storage explains nothing of this
    np.savez(tmp_path / "f64.npz", A=A, B=d.B, C=d.C)
    with pytest.warns(ReorthonormalisedWarning, match="1 rotation"):
        load(tmp_path / "f64.npz")
