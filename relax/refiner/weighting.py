r"""How the ``"ml"`` problem weights its tangent residuals: :math:`W_i = \Sigma_i^{-1}` per
measurement.

Each weighting gives the Gauss–Newton information, gradient and cost from the raw residuals
``(r (n, 6), J (n, 6, 18), B_pred)`` (:meth:`normal`) and the cost alone (:meth:`cost`), formed
from :math:`W_i` directly (no whitening factor): :class:`Diagonal` for B-only noise,
:class:`Dense` for one matrix per measurement, :class:`Linearized` for the variances of a small
variance step followed to first order.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Diagonal", "Dense", "Linearized"]


class Diagonal:
    """The weighting of B-only noise: W = diag(lam), the same for every measurement (times its
    weight).

    Parameters
    ----------
    lam : ndarray, shape (6,)
        Inverse variances per axis.
    w : ndarray, shape (n,), optional
        Weights of the measurements.
    gram : (ndarray (18, 18), ndarray (18, 18)), optional
        The Gram matrices of J's rotation and translation rows (weighted), where formed already.
    """

    def __init__(self, lam, w, gram=None):
        self.lam = lam
        self.rows = lam[None, :] if w is None else lam * w[:, None]  # (1 or n, 6)
        self.gram = gram

    def normal(self, raw):
        """Information (18, 18), gradient (18,) and cost."""
        r, J, _ = raw
        J2 = J.reshape(-1, J.shape[-1])
        if self.gram is not None:  # estimated B: the Gram matrices of the leverage already hold it
            H = self.gram[0] * self.lam[0] + self.gram[1] * self.lam[3]
        else:
            H = J2.T @ (J * np.broadcast_to(self.rows, r.shape)[:, :, None]).reshape(
                -1, J.shape[-1]
            )
        Wr = (r * self.rows).ravel()
        return H, J2.T @ Wr, 0.5 * float(r.ravel() @ Wr)

    def cost(self, r):
        """Half the weighted squared residual of r (n, 6)."""
        return 0.5 * float((r * r * self.rows).sum())


class Dense:
    """A weighting W_i per measurement.

    Parameters
    ----------
    W : ndarray, shape (n, 6, 6)
        Its measurement's weight included.
    """

    def __init__(self, W):
        self.W = W

    def normal(self, raw):
        """Information (18, 18), gradient (18,) and cost."""
        r, J, _ = raw
        J2 = J.reshape(-1, J.shape[-1])
        Wr = (self.W @ r[:, :, None]).ravel()
        return J2.T @ (self.W @ J).reshape(-1, J.shape[-1]), J2.T @ Wr, 0.5 * float(r.ravel() @ Wr)

    def cost(self, r):
        """Half the weighted squared residual of r (n, 6)."""
        return 0.5 * float(r.ravel() @ (self.W @ r[:, :, None]).ravel())


class Linearized:
    r"""The weighting at variances :math:`s + \Delta s` to first order from the terms at s.

    :math:`W_i - \sum_k \Delta s_k W_i G_{k,i} W_i = W_i - \sum_k \Delta s_k U_{k,i}
    U_{k,i}^\top`, so that :math:`H - \sum_k \Delta s_k A_k`, :math:`g - c\,\Delta s` and the
    costs follow from what the variance step already formed. Its error is quadratic in the
    (small) step and vanishes at the fixed point.

    Parameters
    ----------
    t : relax.variance.components._ComponentTerms
        At s, with its information ``H``.
    step : relax.variance.steps.VarianceStep
        The step :math:`\Delta s` and its terms, formed at ``raw``.
    raw : tuple
        The residuals the step was formed at.
    """

    def __init__(self, t, step, raw):
        self.t, self.ds, self.raw = t, step.ds, raw
        self.d12 = np.repeat(step.ds, 3)
        self.H = t.H - np.tensordot(step.ds, step.A, axes=1)
        self.c, self.Ur = step.c, step.Ur

    def _quadratic(self, r, Ur):
        """Per measurement r^T W r - sum_k ds_k |U_k^T r|^2, weighted, summed."""
        t = self.t
        rWr = np.einsum("ni,ni->n", r, (t.W @ r[:, :, None])[..., 0]) - (Ur * Ur) @ self.d12
        return float(t.w @ rWr)

    def normal(self, raw):
        """Information (18, 18), gradient (18,) and cost (from the step's terms at its
        residuals)."""
        if raw is not self.raw:
            W = self.t.W - (self.t.U * self.d12) @ self.t.U.swapaxes(1, 2)
            return Dense(W * self.t.w[:, None, None]).normal(raw)
        r, J, _ = raw
        Wr = (self.t.W @ r[:, :, None])[..., 0] * self.t.w[:, None]
        g = J.reshape(-1, 18).T @ Wr.ravel() - self.c @ self.ds
        return self.H, g, 0.5 * self._quadratic(r, self.Ur)

    def cost(self, r):
        """Half the weighted squared residual of r (n, 6)."""
        return 0.5 * self._quadratic(r, (r[:, None, :] @ self.t.U)[:, 0])
