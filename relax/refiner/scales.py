r"""B's noise scales from residuals: the closed-form profiled maximum and its degrees of freedom.

With :math:`S_r(\theta) = \sum_i |r_{i,\omega}|^2` and :math:`S_t` likewise, minimising the
negative log-likelihood over :math:`\sigma_r, \sigma_t` leaves
:math:`F(\theta) = \tfrac{3n}{2}(\log S_r + \log S_t)` (:func:`profiled_nll`). Because
:math:`\log` is concave, :math:`F(\theta') - F(\theta) \le \tfrac{3n}{2}
\big(\tfrac{S_r(\theta') - S_r(\theta)}{S_r(\theta)} + \dots\big)`, so any step that lowers
the cost weighted by the current scales lowers :math:`F`: resetting the scales after every
accepted step is a majorize–minimize scheme for the profiled likelihood.

References
----------
D. R. Hunter, K. Lange, "A tutorial on MM algorithms", The American Statistician
58(1):30–37, 2004. https://doi.org/10.1198/0003130042836
"""

from __future__ import annotations

import numpy as np

from .._lapack import newton_step
from ..residuals import tangent_residuals

__all__ = ["estimate_noise_scales", "profiled_nll"]

_SCALE_FLOOR = 1e-12


def estimate_noise_scales(r, n_params=18, weights=None, leverage=None):
    r"""Per-axis rotation and translation scales of B from residuals.

    .. math::

        \hat\sigma_r^2 = \frac{\sum_i w_i |r_{i,\omega}|^2}{3\sum_i w_i - h_r},\qquad
        \hat\sigma_t^2 = \frac{\sum_i w_i |r_{i,v}|^2}{3\sum_i w_i - h_t}

    with :math:`h_r + h_t = ` ``n_params`` the degrees of freedom the fit took
    from each part (the hat matrix's trace over the rotation and translation
    rows; an even split when not given). Unbiased to first order at the
    maximum-likelihood estimate; :math:`w_i` are frequency weights (0 drops a
    measurement).

    Parameters
    ----------
    r : ndarray, shape (n, 6)
        Tangent residuals :math:`(\omega, v)`.
    n_params : int
        Parameters fitted (18 for X, Y, Z).
    weights : ndarray, shape (n,), optional
    leverage : (float, float), optional
        :math:`(h_r, h_t)`.

    Returns
    -------
    (float, float)
        ``(sigma_r [rad], sigma_t [m])``.
    """
    r = np.asarray(r, dtype=float)
    if r.ndim != 2 or r.shape[1] != 6:
        raise ValueError(f"Expected `r` to have shape (n, 6), got {r.shape}")
    return profiled_scales(sums_of_squares(r, weights), n_params, leverage)


def sums_of_squares(r, weights):
    """(weighted sum of |r_omega|^2, of |r_v|^2, 3 * sum of weights) of residuals (n, 6)."""
    w = np.ones(len(r)) if weights is None else np.asarray(weights, dtype=float)
    ss_r = float(w @ np.sum(r[:, :3] ** 2, axis=1))
    return ss_r, float(w @ np.sum(r[:, 3:] ** 2, axis=1)), 3.0 * float(np.sum(w))


def profiled_scales(sums, n_params=18, leverage=None):
    """:func:`estimate_noise_scales` from :func:`sums_of_squares`."""
    ss_r, ss_t, count = sums
    h_r, h_t = (n_params / 2.0, n_params / 2.0) if leverage is None else leverage
    return (
        max(np.sqrt(ss_r / max(count - h_r, 1.0)), _SCALE_FLOOR),
        max(np.sqrt(ss_t / max(count - h_t, 1.0)), _SCALE_FLOOR),
    )


def gram(J, sw=None):
    """Gram matrices (18, 18) of the rotation and of the translation rows of J (n, 6, 18), each row
    times its measurement's square-root weight ``sw`` (n,)."""
    Jw = J if sw is None else J * sw[:, None, None]
    p = J.shape[-1]  # 18 for X, Y, Z; 6 per unknown of any chain
    Jr, Jt = Jw[:, :3].reshape(-1, p), Jw[:, 3:].reshape(-1, p)
    return Jr.T @ Jr, Jt.T @ Jt


def leverage(grams, scales):
    r"""Degrees of freedom taken from the rotation and translation rows.

    The hat matrix's trace over each, :math:`h_r = \operatorname{tr}(H^{-1} M_r)/\sigma_r^2` with
    :math:`M_r` the Gram matrix of the rotation rows of J and
    :math:`H = M_r/\sigma_r^2 + M_t/\sigma_t^2`.

    Parameters
    ----------
    grams : (ndarray (18, 18), ndarray (18, 18))
        From :func:`gram`.
    scales : (float, float)
        B's rotation and translation scales.

    Returns
    -------
    (float, float)
        :math:`(h_r, h_t)`, summing to the parameters (18 for X, Y, Z).
    """
    Mr, Mt = grams
    vr, vt = np.square(scales)
    p = Mr.shape[0]
    Hinv = newton_step(Mr / vr + Mt / vt, np.zeros(p))[1]
    h_r = float(np.sum(Hinv * Mr)) / vr
    return h_r, p - h_r


def profiled_nll(data, Ts, sw=None):
    """B-only profiled negative log-likelihood :math:`\\tfrac{3n}{2}(\\log S_r + \\log S_t)`.

    Parameters
    ----------
    data : CalibrationData
    Ts : ndarray, shape (3, 4, 4)
        X, Y, Z.
    sw : ndarray, shape (n,), optional
        Square-root weights of the measurements.

    Returns
    -------
    float
    """
    r = tangent_residuals(data.A, data.B, data.C, *Ts, jacobian=False)[0]
    ss_r, ss_t, count = sums_of_squares(r, None if sw is None else sw**2)
    return 0.5 * count * (np.log(max(ss_r, 1e-300)) + np.log(max(ss_t, 1e-300)))
