r"""What a whole-estimate certificate says, in three separate answers, and why when it says no.

:func:`relax.sdp.se3_relax.certify_se3` certifies the *polished* point: the SE(3) surrogate's
local optimum reached from the estimate. Three questions are kept apart:

1. **tight** (:func:`gap_verdict`): is the polished point globally optimal for the surrogate?
   The gap :math:`f - \beta` (cost minus certified bound) is reported relative to the cost
   (``relative_gap``) and the rounding of the bound's arithmetic separately (``rounding``,
   absolute, and ``rounding_relative``); tight when
   :math:`f - \beta \le \mathrm{tol}\, f + \mathrm{rounding}`. No floor in a denominator: a gap
   of 5.5e-5 of the cost is 5.5e-5, however small the cost. Noise-free data (cost ~0) are tight
   when the gap is within the rounding.
2. **estimate_in_basin** (:func:`basin`): is the estimate itself that optimum, to its own
   precision? The tangent difference :math:`\xi` (18, right perturbations) from the estimate to
   the certified optimum, against the estimate's Laplace covariance
   :math:`\Sigma = \mathcal I^{-1}` (:func:`relax.information.fisher_information`, same noise
   model): in the basin when every pose's rotation and translation difference lies within its
   own 95 % region (:math:`\chi^2_3`). With outliers and no robust loss the polished point can
   be certified tight while lying degrees away from the ML estimate: tight, not in the basin.
3. **reason** (:func:`reason`): when not tight, why, in words.
"""

from __future__ import annotations

import numpy as np

from ..information import fisher_information
from ..se3 import inverse_transform, log_se3

__all__ = [
    "gap_verdict",
    "basin",
    "basin_of",
    "reason",
    "degenerate_weights",
    "partly_floored",
    "BASIN_LEVEL",
    "BASIN_CHI2",
]

#: Coverage of the estimate's region that counts as "in the basin".
BASIN_LEVEL = 0.95
#: :math:`\chi^2_3` quantile at :data:`BASIN_LEVEL` (scipy.stats.chi2.ppf(0.95, 3)).
BASIN_CHI2 = 7.814727903251179
#: A noise component at or below this (rad or m) is the refiner's floor, not a measured noise.
NOISE_FLOOR = 1e-9


def gap_verdict(cost, bound, rounding, tol):
    """The gap's record: relative to the cost, the rounding apart, consistency and tightness.

    Parameters
    ----------
    cost, bound, rounding : float
        The surrogate at the polished point, the certified bound, the bound's rounding size.
    tol : float
        Relative gap accepted as tight.

    Returns
    -------
    dict
        ``gap`` (cost - bound), ``relative_gap`` (gap / cost; inf for a positive gap over a
        zero cost), ``rounding_relative``, ``consistent`` (the bound not above the cost beyond
        tolerance and rounding), ``tight``, ``tight_by_rounding`` (tight only thanks to the
        rounding allowance).
    """
    gap = float(cost - bound)
    allowance = tol * max(cost, 0.0) + rounding

    def rel(x):
        return float(x / cost) if cost > 0 else (0.0 if x <= 0 else float("inf"))

    consistent = -gap <= allowance  # a PSD certificate cannot give a bound above the cost
    tight = consistent and gap <= allowance
    return {
        "gap": gap,
        "relative_gap": rel(gap),
        "rounding_relative": rel(rounding),
        "consistent": bool(consistent),
        "tight": bool(tight),
        "tight_by_rounding": bool(tight and abs(gap) > tol * max(cost, 0.0)),
    }


def basin(data, estimate, optimum, model):
    r"""Whether ``optimum`` lies within the estimate's 95 % intervals (module docstring).

    The reported distances are per pose and part (the rotation of X, the translation of Y, ...),
    so each is tested against its own region: the 3-vector :math:`\xi_b` of block ``b`` (six
    blocks) against the block :math:`\Sigma_{bb}` of the Laplace covariance
    :math:`\Sigma = \mathcal I^{-1}` (pseudo-inverse when singular),
    :math:`\xi_b^\top \Sigma_{bb}^{-1} \xi_b \le \chi^2_3(0.95)`.

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate
    optimum : tuple of three ndarray, shape (4, 4)
        The certified optimum (X, Y, Z).
    model : NoiseModel
        The noise model of the estimate (the surrogate's, unnormalised).

    Returns
    -------
    dict
        ``basin_mahalanobis`` (the largest block's :math:`\sqrt{\xi_b^\top \Sigma_{bb}^{-1}
        \xi_b}`), ``basin_threshold`` (:math:`\sqrt{\chi^2_3(0.95)}`), ``estimate_in_basin``.
    """
    est = [np.asarray(T, float) for T in estimate.transforms]
    info = fisher_information(data.A, data.B, data.C, *est, model)
    cov = np.linalg.pinv(0.5 * (info + info.T), hermitian=True)
    return basin_of(est, optimum, cov)


def basin_of(est, optimum, cov):
    """:func:`basin` given the estimate's poses (k of (4, 4)), the optimum's and the Laplace
    covariance (6k, 6k) of right perturbations (any chain's, rotation first per pose)."""
    xi = np.concatenate(
        [log_se3(inverse_transform(a) @ b) for a, b in zip(est, optimum, strict=True)]
    )
    blocks = [slice(3 * k, 3 * k + 3) for k in range(2 * len(est))]
    m2 = max(float(xi[b] @ np.linalg.pinv(cov[b, b], hermitian=True) @ xi[b]) for b in blocks)
    return {
        "basin_mahalanobis": float(np.sqrt(max(m2, 0.0))),
        "basin_threshold": float(np.sqrt(BASIN_CHI2)),
        "estimate_in_basin": bool(m2 <= BASIN_CHI2),
    }


def _components(model):
    """(name, value, unit) of every noise component of the model (0: taken as exact): a
    NoiseModel, or a chain's mapping of stream name to (rad, m) or None."""
    items = model.items() if isinstance(model, dict) else ((k, getattr(model, k)) for k in "BAC")
    for name, pair in items:
        if pair is not None:
            yield from (
                (f"{name}'s {what}", float(v), unit)
                for v, what, unit in zip(
                    pair, ("rotation", "translation"), ("rad", "m"), strict=True
                )
            )


def degenerate_weights(model):
    """Words for the noise components at the refiner's floor, or None.

    Such a component (the data fit that part exactly: n = 3 or 4, or noise-free data) weighs
    the surrogate's other part by about nothing: a certificate then speaks of the part fitted
    exactly, and says little when only one part is floored (:func:`partly_floored`).
    """
    out = [f"{w} noise {v:.3g} {u}" for w, v, u in _components(model) if 0 < v <= NOISE_FLOOR]
    return ", ".join(out) or None


def partly_floored(model):
    """Some noise components at the refiner's floor and some measured (above it)."""
    values = [v for _, v, _ in _components(model) if v > 0]
    return any(v <= NOISE_FLOOR for v in values) and any(v > NOISE_FLOOR for v in values)


def reason(record, model, converged, max_iter):
    """Why a certificate is not tight, in words (None when it is)."""
    if record["tight"]:
        return None
    parts = []
    if record.get("hidden_by_rounding"):
        parts.append(
            f"the cost ({record['cost']:.3g}) lies within the bound's rounding "
            f"({record['rounding']:.3g}) only because {degenerate_weights(model)} is at the "
            "refiner's floor (the data fit that part exactly, as with few measurements): the "
            "measured part of the cost is too small against it to be certified"
        )
        return "; ".join(parts)
    if not converged:
        parts.append(f"the polish did not reach the surrogate's local optimum in {max_iter} steps")
    if not record["consistent"]:
        parts.append("the bound lies above the cost (inaccurate multipliers)")
    elif record["reduced_eigenvalue"] < 0:
        parts.append(
            "no multipliers found that make the certificate matrix positive semidefinite "
            f"(smallest reduced eigenvalue {record['reduced_eigenvalue']:.3g} after "
            f"{record['evaluations']} evaluations): the relaxation may not be tight for these "
            "data, or the search missed its multipliers"
        )
    else:
        parts.append(
            f"the gap ({record['relative_gap']:.3g} of the cost) exceeds the tolerance and the "
            f"rounding ({record['rounding_relative']:.3g} of the cost)"
        )
    floored = degenerate_weights(model)
    if floored:
        parts.append(
            f"the noise model has {floored} (the refiner's floor: the data fit that part "
            "exactly, as with few measurements), so the weights are degenerate"
        )
    return "; ".join(parts)
