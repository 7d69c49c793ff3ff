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

from relax.se3 import log_se3

__all__ = ["WalkerResiduals", "log_components"]


def _exp_top(xi):
    r"""Top rows ``[R | t]`` (m, 3, 4) of :func:`relax.se3.exp_se3` of ``xi`` (m, 6), by
    Rodrigues' formula: a tenth of exp_se3's time on the walkers' few hundred small rotations
    (its quaternion route keeps large angles orthonormal, which these need not; they agree to
    rounding, tests/unit/uncertainty/test_posterior.py).

    :math:`R = I + a[w] + b[w]^2`, :math:`t = (I + b[w] + c[w]^2) v` with
    :math:`a = \sin\theta/\theta`, :math:`b = (1-\cos\theta)/\theta^2`,
    :math:`c = (\theta-\sin\theta)/\theta^3` (series below 1e-4 rad).
    """
    w, v = xi[:, :3], xi[:, 3:]
    th2 = np.einsum("mi,mi->m", w, w)
    th = np.sqrt(th2)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    sin, cos = np.sin(ths), np.cos(ths)
    a = np.where(small, 1.0 - th2 / 6.0, sin / ths)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - cos) / ths**2)
    c = np.where(small, 1.0 / 6.0 - th2 / 120.0, (ths - sin) / ths**3)
    W = np.zeros((len(xi), 3, 3))
    W[:, 0, 1], W[:, 0, 2], W[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    W[:, 1, 0], W[:, 2, 0], W[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    W2 = w[:, :, None] * w[:, None, :] - th2[:, None, None] * np.eye(3)
    out = np.empty((len(xi), 3, 4))
    out[:, :, :3] = np.eye(3) + a[:, None, None] * W + b[:, None, None] * W2
    V = np.eye(3) + b[:, None, None] * W + c[:, None, None] * W2
    out[:, :, 3] = np.einsum("mij,mj->mi", V, v)
    return out


def _top(T):
    """[vec(T[..., :3, :4]), 1] of the top rows (..., 3, 4) -> (..., 13)."""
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
        xi = delta[:, :18].reshape(K, 3, 6)
        # E_X^-1 = exp(-xi_X); E_Y, E_Z: top rows (3 K, 3, 4)
        E = _exp_top(np.concatenate([-xi[:, 0], xi[:, 1], xi[:, 2]])).reshape(3, K, 3, 4)
        L = (self._left @ _top(E[0]).T).reshape(3, 4, n, K)
        M = (self._mid @ _top(E[1]).T).reshape(3, 4, n, K)
        # E_Z repeated over the measurements: einsum's fast path needs no zero strides
        EZ = np.ascontiguousarray(
            np.broadcast_to(np.moveaxis(E[2], 0, -1)[:, :, None], (3, 4, n, K))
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
