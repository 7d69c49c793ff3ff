"""Cholesky solves and Gauss–Newton steps by LAPACK directly (numpy's wrappers cost more than the
18 x 18 work), shared by the refiner's solvers and the variance-component steps."""

from __future__ import annotations

import numpy as np

# scipy.linalg is imported where first used: it costs ~0.3 s, more than the `axbycz` start-up
# that needs none of it (the import statement of a loaded module costs ~1 us).

__all__ = ["solve_positive", "newton_step"]


def solve_positive(A, b):
    """Solve ``A x = b`` for symmetric positive-definite ``A`` by LAPACK's Cholesky solve.

    Parameters
    ----------
    A : ndarray, shape (m, m)
    b : ndarray, shape (m,) or (m, k)

    Returns
    -------
    ndarray, shape of ``b``, or None
        None where ``A`` is not positive definite.
    """
    from scipy.linalg.lapack import dposv

    _, x, info = dposv(A, b, lower=1)
    return x if info == 0 else None


def newton_step(H, g):
    """Gauss–Newton step ``-H^-1 g`` and the inverse information (pseudo-inverse when
    rank-deficient).

    Parameters
    ----------
    H : ndarray, shape (m, m)
        Symmetric information.
    g : ndarray, shape (m,)
        Gradient.

    Returns
    -------
    step : ndarray, shape (m,)
    Hinv : ndarray, shape (m, m)
    """
    from scipy.linalg.lapack import dpotrf, dpotri

    c, info = dpotrf(H, lower=1, clean=1)
    if info == 0:
        L, info = dpotri(c, lower=1)  # the lower triangle of H^-1 (the upper one is c's: zero)
    if info != 0:
        Hinv = np.linalg.pinv(H)
    else:
        Hinv = L + L.T
        Hinv.flat[:: len(Hinv) + 1] *= 0.5
    return -Hinv @ g, Hinv
