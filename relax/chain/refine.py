"""The ML refinement of any chain's unknowns (the shared solver on :class:`ChainProblem`), with
the Laplace covariance at the result."""

from __future__ import annotations

import time

import numpy as np

from .._lapack import newton_step
from ..errors import DegenerateMotionError
from ..refiner.lm import manifold_lm
from .estimate import ChainEstimate
from .kernel import ChainKernel
from .problem import ChainProblem

__all__ = ["refine_chain"]

#: Relative eigenvalue of the information below which a direction counts as undetermined.
_UNDETERMINED = 1e-10


def _information(problem, raw):
    return problem.normal_equations(raw)[0]


def _check_determined(chain, H):
    """Raise where the information leaves a direction of the unknowns undetermined."""
    w, V = np.linalg.eigh(H)
    if w[-1] <= 0 or w[0] > _UNDETERMINED * w[-1]:
        return
    v = V[:, 0].reshape(-1, 2, 3)
    k = int(np.argmax(np.linalg.norm(v, axis=(1, 2))))
    part = "rotation" if np.linalg.norm(v[k, 0]) >= np.linalg.norm(v[k, 1]) else "translation"
    raise DegenerateMotionError(
        f"The motions leave the {part} of {chain.unknowns[k]} undetermined in {chain.equation!r} "
        f"(information eigenvalue {w[0] / w[-1]:.1e} of the largest); vary the rotation axes "
        f"of the poses"
    )


def refine_chain(data, chain, start, noise=None, max_nfev=100, sw=None, estimate=()):
    """The ML refinement of ``start`` (a ChainEstimate) on the chain's residuals.

    Parameters
    ----------
    data : ChainData
    chain : Chain
    start : ChainEstimate
    noise : mapping of str to (float, float), optional
        Per-stream scales (rad, m); the measured stream's is profiled where not given.
    max_nfev : int
    sw : ndarray, shape (n,), optional
    estimate : iterable of str
        Other streams whose rotation noise is estimated too (variance components,
        :mod:`relax.chain.problem`).

    Returns
    -------
    ChainEstimate
        ``covariance`` the inverse information at the estimate under its noise scales.
    """
    t0 = time.perf_counter()
    streams = data.require(chain)
    kernel = ChainKernel(chain, streams)
    problem = ChainProblem(kernel, streams, noise, sw, estimate)
    result = manifold_lm(problem, start.transforms, max_nfev)
    raw = kernel.evaluate(result.Ts)
    problem.reweight(result.Ts, raw)
    H = _information(problem, raw)
    _check_determined(chain, H)
    cov = newton_step(H, np.zeros(len(H)))[1]
    r = raw[0]
    return ChainEstimate(
        chain.equation,
        dict(zip(chain.unknowns, result.Ts, strict=True)),
        f"{start.method}+ml",
        covariance=cov,
        wall_time=time.perf_counter() - t0,
        diagnostics={
            **result.info,
            **problem.diagnostics(),
            "residual_rms": {
                "rotation_deg": float(np.degrees(np.sqrt(np.mean(r[:, :3] ** 2)))),
                "translation_mm": float(1e3 * np.sqrt(np.mean(r[:, 3:] ** 2))),
            },
            "n": int(kernel.n),
        },
        initial=start,
    )
