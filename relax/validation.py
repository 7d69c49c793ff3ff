"""Input validation at the boundary: every failure is a ``ValueError`` that
names the argument, what was expected and what was given."""

from __future__ import annotations

import warnings

import numpy as np

from .errors import ReorthonormalisedWarning
from .so3 import project_so3

__all__ = [
    "check_transforms",
    "check_transform",
    "orthonormality_deviation",
    "reorthonormalise",
    "precision_tolerance",
    "significant_digits",
    "ORTHO_WARN_TOL",
    "ORTHO_REFUSE_TOL",
]

#: Above this deviation ``max |R^T R - I|`` a rotation is re-orthonormalised, with a warning
#: (arrays given in memory; a file's readers warn only above what its precision explains,
#: :func:`precision_tolerance`).
ORTHO_WARN_TOL = 1e-9
#: Above this deviation a rotation is refused.
ORTHO_REFUSE_TOL = 1e-3
_BOTTOM_TOL = 1e-9


def _as_float_array(value, name):
    try:
        arr = np.array(value, dtype=float)  # a copy: the caller's array is never modified
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"Expected `{name}` to be a numeric array, got {type(value).__name__}: {exc}"
        ) from None
    return arr


def check_transforms(T, name, n=None, min_count=1):
    """Validate a stack of homogeneous transforms and return a clean copy.

    Parameters
    ----------
    T : array_like, shape (n, 4, 4)
    name : str
        Argument name used in error messages.
    n : int, optional
        Required number of transforms.
    min_count : int
        Smallest accepted number of transforms.

    Returns
    -------
    ndarray, shape (n, 4, 4)
        A float64 copy; rotations deviating by more than :data:`ORTHO_WARN_TOL`
        are projected onto SO(3) (with a :class:`ReorthonormalisedWarning`).

    Raises
    ------
    ValueError
        Wrong shape or count, non-finite entries, a bottom row other than
        ``(0, 0, 0, 1)``, a reflection, or a rotation off by more than
        :data:`ORTHO_REFUSE_TOL`. The message names ``name[i]``.
    """
    arr = _as_float_array(T, name)
    if arr.ndim != 3 or arr.shape[1:] != (4, 4):
        raise ValueError(f"Expected `{name}` to have shape (n, 4, 4), got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(
            f"Expected `{name}` to hold {n} transforms (to match the others), got {arr.shape[0]}"
        )
    if arr.shape[0] < min_count:
        raise ValueError(
            f"Expected `{name}` to hold at least {min_count} transforms, got {arr.shape[0]}"
        )
    bad = ~np.isfinite(arr).all(axis=(1, 2))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"Expected `{name}` to be finite, "
            f"but `{name}[{i}]` contains {arr[i][~np.isfinite(arr[i])][0]}"
        )
    bottom = arr[:, 3, :]
    bad = bottom_row_defects(arr)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"Expected the bottom row of `{name}[{i}]` to be (0, 0, 0, 1), got {tuple(bottom[i])}"
        )
    arr[:, 3, :] = [0.0, 0.0, 0.0, 1.0]
    dev, det, bad = rotation_defects(arr)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"Expected the rotation of `{name}[{i}]` to be orthonormal with det +1 "
            f"(tolerance {ORTHO_REFUSE_TOL:g}), "
            f"got max|R^T R - I| = {dev[i]:.3g}, det = {det[i]:.6g}"
        )
    return reorthonormalise(arr, name, ORTHO_WARN_TOL, stacklevel=4)


def orthonormality_deviation(T):
    """``max |R^T R - I|`` of each rotation block of ``T`` (n, 4, 4) or (n, 3, 3), shape (n,)."""
    R = np.asarray(T)[:, :3, :3]
    return np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))


def bottom_row_defects(T):
    """Which of the 4x4 matrices ``T`` (n, 4, 4) have a bottom row other than (0, 0, 0, 1), (n,)."""
    return np.abs(np.asarray(T)[:, 3, :] - [0.0, 0.0, 0.0, 1.0]).max(axis=1) > _BOTTOM_TOL


def rotation_defects(T):
    """Which rotation blocks of ``T`` (n, 4, 4) are no rotation, and by how much.

    Returns
    -------
    dev, det : ndarray, shape (n,)
        :func:`orthonormality_deviation` and the determinant of each block.
    bad : ndarray of bool, shape (n,)
        Off by more than :data:`ORTHO_REFUSE_TOL`, or not proper (det <= 0).
    """
    dev = orthonormality_deviation(T)
    det = np.linalg.det(np.asarray(T)[:, :3, :3])
    return dev, det, (dev > ORTHO_REFUSE_TOL) | (det <= 0)


def reorthonormalise(T, name, warn_tol=ORTHO_WARN_TOL, what="", stacklevel=2):
    """Project the rotations of ``T`` that deviate from SO(3); one warning above ``warn_tol``.

    Parameters
    ----------
    T : ndarray, shape (n, 4, 4)
        Modified in place (pass a copy).
    name : str
        Argument name for the warning.
    warn_tol : float
        Deviations ``max |R^T R - I|`` up to this are projected silently (what the source's
        precision explains); above it, one :class:`ReorthonormalisedWarning` with the count.
    what : str
        Why ``warn_tol`` is what it is, appended to the warning (e.g. the file's digits).

    Returns
    -------
    ndarray, shape (n, 4, 4)
        ``T``: every rotation off by more than :data:`ORTHO_WARN_TOL` (and at most
        :data:`ORTHO_REFUSE_TOL`, with det > 0) projected onto SO(3), so that a data set built
        from it later (subsets, refits) finds nothing more to project or warn about.
    """
    R = T[:, :3, :3]
    dev = orthonormality_deviation(T)
    fix = (dev > ORTHO_WARN_TOL) & (dev <= ORTHO_REFUSE_TOL) & (np.linalg.det(R) > 0)
    loud = fix & (dev > warn_tol)
    if loud.any():
        warnings.warn(
            f"{int(loud.sum())} rotation(s) of `{name}` deviate from orthonormality by up to "
            f"{dev[loud].max():.2g} (> {warn_tol:.2g}{what}); projected onto SO(3)",
            ReorthonormalisedWarning,
            stacklevel=stacklevel,
        )
    if fix.any():
        T[fix, :3, :3] = project_so3(R[fix])
    return T


def significant_digits(text):
    """Significant digits as printed in ``text`` (``"1.2345678e-01"`` -> 8, ``"0.0012"`` -> 2).

    Trailing zeros count (they were printed); a number without a nonzero digit gives 0.
    """
    mantissa = text.strip().lstrip("+-").split("e")[0].split("E")[0]
    digits = mantissa.replace(".", "").lstrip("0")
    return len(digits) if digits.isdigit() else 0


def precision_tolerance(digits=None, dtype=None):
    r"""The orthonormality deviation a source's precision explains.

    Entries of a rotation printed with ``d`` significant digits (entries below 1 in magnitude)
    are rounded by at most :math:`\delta = \tfrac12 10^{-d}`, so
    :math:`|R^T R - I|_{ij} \le 2 \sqrt 3 \delta = \sqrt 3 \, 10^{-d}` to first order; twice
    that (entries printed as 1.000... are rounded at the next digit) is returned. A binary
    source of ``dtype`` gives the same with its machine epsilon. Never below
    :data:`ORTHO_WARN_TOL`.

    Parameters
    ----------
    digits : int, optional
        The most significant digits any rotation entry was printed with.
    dtype : numpy dtype, optional
        The stored floating-point type (float32 data explain about 1e-6).
    """
    tol = ORTHO_WARN_TOL
    if digits:
        tol = max(tol, 2 * np.sqrt(3) * 10.0 ** (-int(digits)))
    if dtype is not None and np.issubdtype(np.dtype(dtype), np.floating):
        tol = max(tol, 4 * np.sqrt(3) * float(np.finfo(dtype).eps))
    return float(tol)


def check_transform(T, name):
    """Validate a single transform (4, 4); see :func:`check_transforms`."""
    arr = _as_float_array(T, name)
    if arr.shape != (4, 4):
        raise ValueError(f"Expected `{name}` to have shape (4, 4), got {arr.shape}")
    return check_transforms(arr[None], name)[0]
