"""Calibrating any chain: an initializer that serves it, then the shared ML refiner."""

from __future__ import annotations

import time

import numpy as np

from .._lapack import newton_step
from ..errors import DegenerateMotionError
from ..refiner.lm import manifold_lm
from ..registry import AUTO, Initializer, Requirements, auto_plan, get_initializer
from .data import ChainData
from .estimate import ChainEstimate
from .kernel import ChainKernel
from .linear import linear_closed_form
from .model import Chain
from .problem import ChainProblem

__all__ = ["calibrate_chain", "chain_data", "refine_chain", "LINEAR"]

#: Relative eigenvalue of the information below which a direction counts as undetermined.
_UNDETERMINED = 1e-10


def chain_data(data):
    """A :class:`ChainData` from ``data`` (a ChainData, a CalibrationData or a dict of
    streams)."""
    if isinstance(data, ChainData):
        return data
    if isinstance(data, dict):
        return ChainData(dict(data))
    if hasattr(data, "measurements") and hasattr(data, "A"):
        return ChainData.from_calibration(data)
    raise ValueError(
        f"Expected `data` to be a ChainData, a CalibrationData or a dict of streams, got "
        f"{type(data).__name__}"
    )


def _linear(data, chain, **options):
    t0 = time.perf_counter()
    Ts, info = linear_closed_form(chain, data.require(chain))
    return ChainEstimate(
        chain.equation,
        dict(zip(chain.unknowns, Ts, strict=True)),
        "linear",
        wall_time=time.perf_counter() - t0,
        diagnostics=info,
    )


#: The Kronecker-style linear closed form of every chain (:mod:`relax.chain.linear`).
LINEAR = Initializer(
    name="linear",
    function=_linear,
    summary="Kronecker-style linear closed form of any chain (lifted rotations, then a linear "
    "least squares for the translations)",
    reference="generalises Wu et al., IEEE T-RO 32(6), 2016, doi:10.1109/TRO.2016.2593042",
    requirements=Requirements(min_measurements=3, chains=("*",)),
    auto_rank=90,
)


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


def _run(spec, data, chain, options):
    spec.requirements.check(data, spec.name)
    return spec(data, chain=chain, **options)


def calibrate_chain(data, chain, init=AUTO, refine=True, noise=None, init_options=None, **options):
    """Calibrate the unknowns of any chain: an initializer, then the ML refiner.

    Parameters
    ----------
    data : ChainData, CalibrationData or dict of str to ndarray (n, 4, 4)
        The streams the chain names.
    chain : str or Chain
        ``"A X B = Y"``, ``"A X = Y B"``, ``"A X = X B"``, ``"A X B Y = Z C W D"``...
    init : str
        An initializer that serves the chain, or ``"auto"``: the serving ones by rank, the next
        tried where one fails (``diagnostics["init_choice"]`` says which and why).
    refine : bool
    noise : mapping of str to (float, float), optional
        Per-stream scales (rad, m); default: the measured stream's profiled, the others exact.
    init_options : dict, optional
    **options
        ``max_nfev`` and ``estimate`` (streams whose rotation noise is a variance component)
        for the refiner.

    Returns
    -------
    ChainEstimate
    """
    data = chain_data(data)
    chain = Chain.parse(chain, streams=data.streams)
    data.require(chain)
    if init == AUTO:
        eligible, skipped = auto_plan(data, chain)
    else:
        spec = get_initializer(init)
        if not spec.requirements.serves(chain):
            raise ValueError(
                f"Expected `init` to be an initializer of {chain.equation!r}, got {init!r}, which "
                f"serves {', '.join(spec.requirements.chains)}"
            )
        eligible, skipped = [spec], []
    failed, est = [], None
    for spec in eligible:
        try:
            est = _run(spec, data, chain, dict(init_options or {}))
            break
        except (ValueError, np.linalg.LinAlgError) as exc:
            if init != AUTO:
                raise
            failed.append({"name": spec.name, "reason": str(exc).splitlines()[0]})
    if est is None:
        kind = (
            DegenerateMotionError
            if failed and all("undetermined" in f["reason"] for f in failed)
            else ValueError
        )
        raise kind(
            f"init 'auto' for {chain.equation!r}: every initializer failed: "
            + "; ".join(f"{f['name']}: {f['reason']}" for f in failed)
        )
    choice = {"requested": init, "used": spec.name, "skipped": skipped, "failed": failed}
    if not refine:
        return est.with_(diagnostics={**est.diagnostics, "init_choice": choice})
    out = refine_chain(
        data,
        chain,
        est,
        noise=noise,
        max_nfev=options.get("max_nfev", 100),
        estimate=options.get("estimate", ()),
    )
    return out.with_(
        diagnostics={**out.diagnostics, "init": est.diagnostics, "init_choice": choice}
    )
