"""Calibrating any chain: an initializer that serves it, then the shared ML refiner
(:mod:`relax.chain.refine`), robust where asked (:mod:`relax.chain.robust`)."""

from __future__ import annotations

import time
import warnings

import numpy as np

from ..errors import DegenerateMotionError, InconsistentDataWarning
from ..registry import AUTO, Initializer, Requirements, auto_plan, get_initializer
from .data import ChainData
from .estimate import ChainEstimate
from .linear import linear_closed_form
from .model import Chain
from .quality import chain_consistency
from .refine import refine_chain
from .robust import robust_chain

__all__ = ["calibrate_chain", "chain_data", "refine_chain", "LINEAR"]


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


def _run(spec, data, chain, options):
    spec.requirements.check(data, spec.name)
    return spec(data, chain=chain, **options)


def calibrate_chain(
    data, chain, init=AUTO, refine=True, noise=None, init_options=None, robust=None, **options
):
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
    robust : {None, "huber", "cauchy", "consensus", "consensus+huber", "consensus+cauchy"}
        Robust estimation after the initializer (:mod:`relax.chain.robust`); the flags (n,) in
        ``diagnostics["inliers"]``.
    **options
        ``max_nfev`` and ``estimate`` (streams whose rotation noise is a variance component)
        for the refiner.

    Returns
    -------
    ChainEstimate
        ``diagnostics["consistency"]`` whether the residuals are within plausible (or the given)
        noise (:func:`relax.chain.quality.chain_consistency`, an
        :class:`~relax.errors.InconsistentDataWarning` when not).
    """
    if robust is not None and not refine:
        raise ValueError(f"Expected `robust` with refine=True, got refine=False and {robust!r}")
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
    failed, est, degenerate = [], None, []
    for spec in eligible:
        try:
            est = _run(spec, data, chain, dict(init_options or {}))
            break
        except (ValueError, np.linalg.LinAlgError) as exc:
            if init != AUTO:
                raise
            failed.append({"name": spec.name, "reason": str(exc).splitlines()[0]})
            # too few or degenerate motions: the verdict "undetermined", not bad input
            degenerate.append(isinstance(exc, DegenerateMotionError))
    if est is None:
        kind = DegenerateMotionError if failed and all(degenerate) else ValueError
        raise kind(
            f"init 'auto' for {chain.equation!r}: every initializer failed: "
            + "; ".join(f"{f['name']}: {f['reason']}" for f in failed)
        )
    choice = {"requested": init, "used": spec.name, "skipped": skipped, "failed": failed}
    if not refine:
        return est.with_(
            diagnostics={
                **est.diagnostics,
                "init_choice": choice,
                "consistency": _consistency(data, chain, est, noise),
            }
        )
    inliers = None
    if robust is not None:
        out = robust_chain(
            data,
            chain,
            est,
            robust,
            init=spec.name,
            init_options=init_options,
            noise=noise,
            max_nfev=options.get("max_nfev", 200),
        )
        inliers = out.diagnostics["inliers"]
    else:
        out = refine_chain(
            data,
            chain,
            est,
            noise=noise,
            max_nfev=options.get("max_nfev", 100),
            estimate=options.get("estimate", ()),
        )
    return out.with_(
        diagnostics={
            **out.diagnostics,
            "init": est.diagnostics,
            "init_choice": choice,
            "consistency": _consistency(data, chain, out, noise, inliers),
        }
    )


def _consistency(data, chain, est, noise, inliers=None):
    record = chain_consistency(data, chain, est, noise, inliers)
    if not record["consistent"]:
        warnings.warn(record["message"], InconsistentDataWarning, stacklevel=3)
    return record
