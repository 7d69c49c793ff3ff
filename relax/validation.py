"""Input validation at the boundary: every failure is a ``ValueError`` that
names the argument, what was expected and what was given."""

from __future__ import annotations

import warnings

import numpy as np

from .errors import ReorthonormalisedWarning
from .so3 import project_so3

__all__ = ["check_transforms", "check_transform", "ORTHO_WARN_TOL", "ORTHO_REFUSE_TOL"]

#: Above this deviation ``max |R^T R - I|`` a rotation is re-orthonormalised, with a warning.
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
    bad = np.abs(bottom - [0.0, 0.0, 0.0, 1.0]).max(axis=1) > _BOTTOM_TOL
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"Expected the bottom row of `{name}[{i}]` to be (0, 0, 0, 1), got {tuple(bottom[i])}"
        )
    arr[:, 3, :] = [0.0, 0.0, 0.0, 1.0]
    R = arr[:, :3, :3]
    dev = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = (dev > ORTHO_REFUSE_TOL) | (det <= 0)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"Expected the rotation of `{name}[{i}]` to be orthonormal with det +1 "
            f"(tolerance {ORTHO_REFUSE_TOL:g}), "
            f"got max|R^T R - I| = {dev[i]:.3g}, det = {det[i]:.6g}"
        )
    fix = dev > ORTHO_WARN_TOL
    if fix.any():
        warnings.warn(
            f"{int(fix.sum())} rotation(s) of `{name}` deviate from orthonormality by up to "
            f"{dev.max():.2g} (> {ORTHO_WARN_TOL:g}); projected onto SO(3)",
            ReorthonormalisedWarning,
            stacklevel=3,
        )
        arr[fix, :3, :3] = project_so3(R[fix])
    return arr


def check_transform(T, name):
    """Validate a single transform (4, 4); see :func:`check_transforms`."""
    arr = _as_float_array(T, name)
    if arr.shape != (4, 4):
        raise ValueError(f"Expected `{name}` to have shape (4, 4), got {arr.shape}")
    return check_transforms(arr[None], name)[0]
