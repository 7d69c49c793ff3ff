"""``axbycz plan CANDIDATES --chain EQUATION``: which poses of another chain to measure next.

CANDIDATES holds the chain's streams but the measured one (CSV ``S_*`` columns or ``.npz``
arrays, :func:`relax.io.load_streams`): the measured stream is predicted at the prior
(noise-free, as for the Cramér–Rao bound) and each candidate's Fisher information is
:func:`relax.chain.information.measurement_information`. The prior: ``--prior PRIOR.json`` (one key
per unknown, as ``calibrate --chain --json`` prints) with the measured stream's ``--noise-S``, or
``--after DATA`` (calibrated, its noise estimated; its information is the design's start). The
criteria ``d`` and ``a`` of :mod:`uncertainty.design`; ``target`` propagates a point through the
frames of X, Y, Z and is refused.
"""

from __future__ import annotations

import time

import numpy as np

from ._chain import chain_noise, load_chain
from ._common import check_writable, print_json, refuse_or_mark


def _refuse_options(args, chain):
    if args.criterion == "target":
        raise ValueError(
            f"`plan --chain '{chain.equation}'`: the target criterion (a point through the frames "
            f"of X, Y, Z) is not yet available for this chain; use --criterion a or d"
        )
    for opt in ("target", "use"):
        if getattr(args, opt) is not None:
            raise ValueError(
                f"`plan --chain '{chain.equation}'`: --{opt} belongs to the target criterion, "
                f"not yet available for this chain"
            )
    if args.prior == "builtin":
        raise ValueError(
            f"`plan --chain '{chain.equation}'`: --prior builtin is the simulated A X B = Y C Z "
            f"cell; give --prior PRIOR.json (calibrate --chain --json) or --after DATA"
        )


def _prior(args, chain):
    """``(chain, prior (k, 4, 4), scales, I0 or None, verdict or None)``."""
    from relax.calibrate import calibrate
    from relax.chain.information import measurement_information
    from relax.chain.quality import chain_findings
    from relax.quality import judge
    from uncertainty.candidates import load_prior

    if args.prior:
        noise = chain_noise(args, chain)
        if not noise or chain.measured not in noise:
            raise ValueError(
                f"Expected `--noise-{chain.measured}` ROT_DEG,TRANS_MM (the measured stream of "
                f"{chain.equation!r}) with `--prior` (or `--after DATA` to estimate it)"
            )
        return chain, np.stack(load_prior(args.prior, chain.unknowns)), noise, None, None
    if not args.after:
        raise ValueError(
            f"Expected `--prior PRIOR.json` (`calibrate --chain --json`) or `--after DATA` with "
            f"`--chain '{chain.equation}'`"
        )
    chain, data = load_chain(args.after, chain.equation)
    noise = chain_noise(args, chain)
    est = calibrate(data, chain=chain, noise=noise)
    verdict = judge(chain_findings(data, est), est)
    if not refuse_or_mark(verdict, args.accept_inconsistent, est):
        return chain, None, None, None, verdict
    scales = {
        **(noise or {}),
        chain.measured: tuple(est.diagnostics["noise"]["scales"][chain.measured]),
    }
    I0 = measurement_information(chain, data.require(chain), est.transforms, scales).sum(0)
    return chain, est.transforms, scales, I0, verdict


def plan_chain_command(args, chain):
    """The ``plan`` command for a chain other than the default (exit status)."""
    from relax.chain import ChainEstimate
    from relax.chain.information import measurement_information, predicted_streams
    from relax.io import load_streams, save_streams
    from uncertainty import design

    t0 = time.perf_counter()
    _refuse_options(args, chain)
    out = check_writable(args.out, args.force) if args.out else None
    chain, prior, scales, I0, verdict = _prior(args, chain)
    if prior is None:
        return verdict.exit_code
    pool = load_streams(args.candidates, [s for s in chain.streams if s != chain.measured])
    if args.n < 1 or args.n > pool.n:
        raise ValueError(
            f"Expected `--n` between 1 and the {pool.n} candidates of {args.candidates!r}, "
            f"got {args.n}"
        )
    streams = predicted_streams(chain, pool.streams, prior)
    contributions = measurement_information(chain, streams, prior, scales)
    p = chain.n_params
    names = [f"{u}.{c}" for u in chain.unknowns for c in ("wx", "wy", "wz", "vx", "vy", "vz")]
    criterion = design.make_criterion(args.criterion, n_params=p)
    d = design.plan(contributions, args.n, criterion, I0, names=(names, ", ".join(chain.unknowns)))
    base = np.zeros((p, p)) if I0 is None else I0
    rnd = design.random_figures(contributions, args.n, criterion, base, args.random, 0)
    value = design.design_figures(d.info, criterion)["criterion"]
    bound = d.bound if args.criterion != "d" else -d.bound
    se = ChainEstimate(
        chain.equation, dict(zip(chain.unknowns, prior)), "plan", covariance=np.linalg.inv(d.info)
    ).standard_errors()
    if out is not None:
        save_streams(pool.subset(d.selected), out, overwrite=True)
    result = {
        "chain": chain.equation,
        "selected": [int(i) for i in d.selected],
        "predicted": {
            "criterion": value,
            "criterion_name": args.criterion,
            "bound": bound,
            "rounding_gap": d.gap,
            "method": d.method,
            "standard_errors": se,
        },
        "random": {"criterion": rnd["criterion"], "subsets": args.random},
        "n_candidates": pool.n,
        "noise": {k: [float(v) for v in s] for k, s in scales.items()},
        "wall_time_s": time.perf_counter() - t0,
    }
    if verdict is not None:
        result.update(verdict.to_dict())
    if args.json:
        print_json(result)
        return 0
    if verdict is not None:
        print(f"{args.after}: {verdict.line()}")
    print(
        f"chosen {args.n} of {pool.n} candidates of {chain.equation} ({d.method}), "
        "in measuring order:"
    )
    print("  " + " ".join(str(i) for i in d.selected))
    what = {
        "a": "trace of the Cramér-Rao covariance, rad^2 and m^2",
        "d": "log det of the information",
    }
    print(
        f"criterion {args.criterion} ({what[args.criterion]}): {value:.6g}; relaxation bound "
        f"{bound:.6g} (rounding gap {d.gap:.3g}); median of {args.random} random "
        f"{args.n}-pose subsets {rnd['criterion']:.6g}"
    )
    print(
        "predicted standard errors (per axis, RMS of the three): "
        + "; ".join(
            f"{u} {v['rotation_deg']:.4f} deg, {v['translation_mm']:.4f} mm" for u, v in se.items()
        )
    )
    if out is not None:
        print(f"wrote {out}")
    return 0
