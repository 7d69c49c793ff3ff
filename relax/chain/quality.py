r"""Whether a chain's fit explains its data: the consistency record every command's verdict reads.

The rule of A X B = Y C Z (:func:`relax.diagnostics.check_consistency`), on the chain's residuals
at the measured stream: with the measured stream's noise given, each residual is whitened by its
covariance (:func:`relax.chain.problem.stream_covariances`, the other streams' given scales
propagated) and the median whitened norm is compared with three times the median of
:math:`\chi_6`; without it (the scales profiled, which fit any residuals by construction), the
median rotation and translation residuals are compared with three times what the plausible
per-axis noise of robot kinematics and a tracker gives (1 deg, 5 mm,
:data:`relax.diagnostics.PLAUSIBLE_NOISE`). :func:`relax.quality.judge` turns the record into
the verdict (``ok``, ``warning``, ``inconsistent``), as for A X B = Y C Z.
"""

from __future__ import annotations

import numpy as np

from ..diagnostics.consistency import check_units, residual_consistency
from ..diagnostics.findings import fit_findings
from .kernel import ChainKernel
from .problem import stream_covariances

__all__ = ["chain_consistency", "chain_findings"]


def chain_consistency(data, chain, estimate, noise=None, inliers=None) -> dict:
    """The consistency record of ``estimate`` on ``data`` (the keys of
    :func:`relax.diagnostics.check_consistency`).

    Parameters
    ----------
    data : relax.chain.ChainData
    chain : relax.chain.Chain
    estimate : relax.chain.ChainEstimate
    noise : mapping of str to (float, float), optional
        Given per-stream scales (rad, m); whitened only where the measured stream's is given.
    inliers : ndarray of bool, shape (n,), optional
        Judge these (a robust fit's inliers).
    """
    streams = data.require(chain)
    kernel = ChainKernel(chain, streams)
    Ts = estimate.transforms
    r = kernel.evaluate(Ts, jacobian=False)[0]
    e = None
    scales = {k: v for k, v in dict(noise or {}).items() if v is not None}
    if chain.measured in scales:
        Sigma = stream_covariances(kernel, Ts, streams, scales)
        e = np.sqrt(np.einsum("ni,ni->n", r, np.linalg.solve(Sigma, r[..., None])[..., 0]))
    return residual_consistency(
        r,
        {"n": kernel.n, "measured": chain.measured},
        inliers,
        e,
        unknowns=", ".join(chain.unknowns),
        advice="check each stream's direction (an inverted transform) and units, and the "
        "rows' correspondence",
    )


def chain_findings(data, estimate) -> list:
    """The findings every command judges a chain's fit with: the consistency record, a refiner
    that stopped early, and translations that look like millimetres (:func:`check_units`)."""
    return fit_findings(estimate.diagnostics) + check_units(data)
