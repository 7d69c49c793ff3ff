r"""The sampler's hot path: tangent residuals of many walkers at once, component-major.

For walker k and measurement i the residual is :math:`\log(B_i^{-1}\hat B_i)` with
:math:`B_i^{-1}\hat B_i = B_i^{-1} E_X^{-1} U_i E_Y V_i E_Z` (:math:`U_i = (A_i X)^{-1} Y`,
:math:`V_i = C_i Z`, :math:`E = \exp(\delta^\wedge)`). The first two factors are linear in
:math:`E_X^{-1}` and :math:`E_Y`, so each is one matrix product over all walkers and measurements
(:class:`WalkerResiduals`); the rest is 3x4 block algebra per (measurement, walker) on arrays
laid out entry first, (3, 4, n, K), where :func:`numpy.einsum` runs over contiguous memory:
numpy's batched ``@`` on (K, n, 3, 3) stacks cost eight times as much (measured at n = 120,
K = 44: 0.9 ms against 0.11 ms per product).
"""

from __future__ import annotations

import numpy as np

from relax.se3 import exp_se3, inverse_transform, log_se3

__all__ = ["WalkerResiduals", "log_components"]


def _top(T):
    """[vec(T[..., :3, :4]), 1] of shape (..., 13)."""
    top = T[..., :3, :4].reshape(T.shape[:-2] + (12,))
    return np.concatenate([top, np.ones(T.shape[:-2] + (1,))], axis=-1)


def _compose(a, b):
    """Top rows (3, 4, ...) of the products of rigid transforms given by their top rows
    ``a``, ``b`` (3, 4, ...), entry first."""
    out = np.einsum("ia...,aj...->ij...", a[:, :3], b)
    out[:, 3] += a[:, 3]
    return out


class WalkerResiduals:
    """Residuals (6, n, K) of the walkers' parameter rows, entry first.

    Parameters
    ----------
    K_left, K_mid : ndarray, shape (13, n * 12)
        ``[vec(T[:3, :4]), 1] @ K`` gives the top rows (n, 3, 4) of :math:`B_i^{-1}T` and of
        :math:`U_i T V_i` (:func:`uncertainty.posterior.model._affine_left`, ``_affine_sandwich``).
    """

    def __init__(self, K_left, K_mid):
        n = K_left.shape[1] // 12
        self.n = n

        # (12 n, 13): rows in (entry, measurement) order, so one product gives entry-first blocks
        def entry_first(K):
            return np.ascontiguousarray(K.reshape(13, n, 12).transpose(2, 1, 0).reshape(12 * n, 13))

        self._left, self._mid = entry_first(K_left), entry_first(K_mid)

    def __call__(self, delta):
        """Residuals (6, n, K) (rotation first) at parameter rows ``delta`` (K, >= 18)."""
        delta = np.asarray(delta, dtype=float)
        K, n = delta.shape[0], self.n
        E = exp_se3(delta[:, :18].reshape(K, 3, 6))
        L = (self._left @ _top(inverse_transform(E[:, 0])).T).reshape(3, 4, n, K)
        M = (self._mid @ _top(E[:, 1]).T).reshape(3, 4, n, K)
        # E_Z repeated over the measurements: einsum's fast path needs no zero strides
        EZ = np.ascontiguousarray(
            np.broadcast_to(np.moveaxis(E[:, 2, :3, :4], 0, -1)[:, :, None], (3, 4, n, K))
        )
        Q = _compose(_compose(L, M), EZ)
        return log_components(Q[:, :3], Q[:, 3])


def log_components(R, t):
    r""":func:`relax.se3.log_se3` of transforms given entry first: ``R`` (3, 3, \*S) and
    ``t`` (3, \*S). Returns (6, \*S), rotation first.

    :math:`\theta = \operatorname{atan2}(\sin\theta, \cos\theta)` from the skew part and the
    trace (no quaternion branches) is exact below 90°; the rare entries above that go through
    :func:`relax.se3.log_se3`.
    """
    s = 0.5 * np.stack([R[2][1] - R[1][2], R[0][2] - R[2][0], R[1][0] - R[0][1]])
    sn = np.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
    c = 0.5 * (R[0][0] + R[1][1] + R[2][2] - 1.0)
    th = np.arctan2(sn, c)
    small = th < 1e-4
    if np.any(small):  # the series (rare: a sampled residual rotation below 0.006°)
        ths, sns = np.where(small, 1.0, th), np.where(small, 1.0, sn)
        f = np.where(small, 1.0 + th * th / 6.0, th / sns)
        k = np.where(
            small, 1.0 / 12.0 + th * th / 720.0, 1.0 / ths**2 - (1.0 + c) / (2.0 * ths * sns)
        )
    else:
        f = th / sn
        k = 1.0 / (th * th) - (1.0 + c) / (2.0 * th * sn)
    w = f * s
    t = np.asarray(t)
    wt = _cross(w, t)
    out = np.concatenate([w, t - 0.5 * wt + k * _cross(w, wt)])
    wide = c < 1e-6  # angles near or above 90°: the robust quaternion route
    if np.any(wide):
        T = np.zeros((int(wide.sum()), 4, 4))
        for i in range(3):
            for j in range(3):
                T[:, i, j] = R[i][j][wide]
            T[:, i, 3] = t[i][wide]
        T[:, 3, 3] = 1.0
        out[:, wide] = log_se3(T).T
    return out


def _cross(a, b):
    """Cross products of entry-first 3-vectors (3, ...)."""
    return np.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )
