"""``axbycz posterior FILE``: sample the posterior over X, Y, Z with emcee."""

from __future__ import annotations

import warnings

import numpy as np

from ._chain import add_chain_argument, refuse_chain
from ._common import (
    INCONSISTENT_MARK,
    add_accept_argument,
    add_data_argument,
    add_init_argument,
    add_noise_arguments,
    check_writable,
    data_line,
    init_line,
    load_data,
    noise_from_args,
    print_json,
    refuse_or_mark,
)

NAME = "posterior"
HELP = (
    "sample the posterior over X, Y, Z (emcee): 95% intervals in mm and deg, covariance, "
    "diagnostics"
)
ORDER = 30


def add_sampler_arguments(p):
    """Options shared with ``axbycz report``."""
    add_data_argument(p)
    add_init_argument(p)
    add_noise_arguments(
        p,
        "known {what} noise, per-axis standard deviations (default: the scales are unknown "
        "and sampled, see --noise-estimate)",
    )
    p.add_argument(
        "--noise-estimate",
        choices=("auto", "B", "ABC"),
        default="auto",
        help="with no --noise-*: which noise scales are unknown, as the refiner chooses: B's "
        "only, also A's and C's rotation scales (ABC), or auto (ABC where the refiner's score "
        "test finds robot noise; the default)",
    )
    p.add_argument(
        "--sample-noise",
        action="store_true",
        help="sample B's log noise scales explicitly instead of integrating them out",
    )
    p.add_argument(
        "--walkers", type=int, default=None, help="emcee walkers (default 4 x dimension)"
    )
    p.add_argument(
        "--max-steps",
        type=int,
        default=20000,
        help="cap on steps (a warning if reached; default 20000)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--progress", action="store_true", help="show emcee's progress bar (needs tqdm)")
    p.add_argument(
        "--hdf5", default=None, metavar="PATH", help="save the chain to an HDF5 file (needs h5py)"
    )
    p.add_argument("--resume", action="store_true", help="continue the chain saved in --hdf5")
    add_accept_argument(p)


def add_arguments(p):
    add_chain_argument(p, served=False)
    add_sampler_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--samples",
        default=None,
        metavar="OUT.npz",
        help="write the posterior draws: arrays X, Y, Z of shape (S, 4, 4), delta (S, 18), "
        "and the verdict",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing --samples file")


def judged_estimate(args, data, noise):
    """``calibrate``'s fit of ``data`` and its verdict (:func:`relax.quality.judge`), refused or
    marked as ``calibrate`` does it: ``(estimate, verdict, go_on)``.

    Every command that fits the user's data before its own work uses it (``posterior``,
    ``report``, ``plot``, ``validate``, ``plan --after``); ``args.init`` where the command has
    ``--init``, else ``"auto"``, and ``args.accept_inconsistent``.
    """
    from relax import calibrate
    from relax.errors import InconsistentDataWarning
    from relax.quality import estimate_findings, judge
    from relax.registry import AUTO

    with warnings.catch_warnings():
        # Inconsistency is said once, by refuse_or_mark, not also as a stray warning line.
        warnings.simplefilter("ignore", InconsistentDataWarning)
        est = calibrate(data, init=getattr(args, "init", AUTO), noise=noise)
    verdict = judge(estimate_findings(data, est), est)
    return est, verdict, refuse_or_mark(verdict, args.accept_inconsistent, est)


def sample(args):
    """The data set, its posterior and the verdict on its fit from the parsed arguments.

    The posterior is None when the verdict refuses the data (the caller exits with
    ``verdict.exit_code``).
    """
    from uncertainty.posterior import sample_posterior

    data = load_data(args.file)
    given = noise_from_args(args)
    noise = args.noise_estimate if given is None else given
    est, verdict, go_on = judged_estimate(args, data, noise)
    if not go_on:
        return data, None, verdict
    post = sample_posterior(
        data,
        estimate=est,
        noise=noise,
        sample_noise=args.sample_noise,
        walkers=args.walkers,
        max_steps=args.max_steps,
        rng=args.seed,
        progress=args.progress,
        backend=args.hdf5,
        resume=args.resume,
        init=args.init,
    )
    return data, post, verdict


def noise_line(post):
    """One line: which noise model the posterior used, and why."""
    sel = post.noise_selection or {}
    model = sel.get("model", post.mode)
    if model == "given":
        return "noise model: given (--noise-*), scales fixed"
    why = f"requested {sel.get('requested')}"
    if sel.get("abc_score") is not None:
        why += f"; score test for A and C noise {sel['abc_score']:.2f}"
        if sel.get("threshold") is not None:
            why += f" vs {sel['threshold']:.2f}"
    unknown = "B, A and C rotation" if model == "ABC" else "B"
    return f"noise model: {model} ({unknown} scales unknown, sampled; {why})"


def run(args):
    refuse_chain(args, NAME, "the emcee posterior over the unknowns")
    if args.samples is not None:
        if not str(args.samples).endswith(".npz"):
            raise ValueError(f"Expected `--samples` to name a .npz file, got {args.samples!r}")
        path = check_writable(args.samples, args.force)
    data, post, verdict = sample(args)
    if post is None:
        return verdict.exit_code
    if args.samples is not None:
        X, Y, Z = post.transforms
        extra = {} if post.noise_samples is None else {"sigma_B": post.noise_samples[:, :2]}
        extra["verdict"] = np.array(verdict.verdict)
        if post.mode == "components":
            extra["sigma_AC_rotation"] = post.noise_samples[:, 2:]
        np.savez_compressed(
            path,
            X=X,
            Y=Y,
            Z=Z,
            delta=post.samples,
            parameter_names=np.array(post.names[:18]),
            **extra,
        )
    if args.json:
        out = {**post.summary(), **verdict.to_dict()}
        if args.samples is not None:
            out["samples_file"] = str(path)
        print_json(out)
        return 0
    if verdict.verdict == "inconsistent":
        print(f"{INCONSISTENT_MARK} (accepted with --accept-inconsistent)")
    # the noise model is named once, by noise_line (post.mode is the sampler's internal name)
    print(f"{data_line(args.file, data)}  estimate={post.estimate.method}")
    print(verdict.line())
    if "init_choice" in post.estimate.diagnostics:
        print(init_line(post.estimate.diagnostics["init_choice"]))
    print(noise_line(post))
    print("95% credible intervals (right perturbation X = X_hat exp(delta)):")
    print(f"  {'coordinate':<8} {'unit':<4} {'mean':>9} {'sd':>8} {'2.5%':>9} {'97.5%':>9}")
    for i in post.intervals():
        print(
            f"  {i['name']:<8} {i['unit']:<4} {i['mean']:+9.4f} {i['sd']:8.4f} "
            f"{i['lower']:+9.4f} {i['upper']:+9.4f}"
        )
    s = post.summary()
    if "noise_B" in s:
        nb = s["noise_B"]
        of = " (A, B and C together)" if "noise_A" in s else ""
        print(
            f"B noise (median, per axis): {nb['sigma_rotation_deg'][1]:.4f} deg, "
            f"{nb['sigma_translation_mm'][1]:.4f} mm{of}"
        )
    for key in ("noise_A", "noise_C"):
        if key in s:
            q = s[key]["sigma_rotation_deg"]
            print(
                f"{key[-1]} rotation noise (median, 95% interval, per axis): {q[1]:.4f} deg "
                f"[{q[0]:.4f}, {q[2]:.4f}]"
            )
    print(
        f"emcee: {post.walkers} walkers x {post.steps} steps, tau max {post.tau.max():.2f} steps, "
        f"acceptance {post.acceptance:.3f}, ESS {post.ess:.0f}, "
        f"{'converged' if post.converged else 'NOT converged'}, "
        f"{post.wall_time:.2f} s"
    )
    if args.samples is not None:
        print(f"draws written to {path} ({len(post.samples)} x (4, 4) each of X, Y, Z)")
    return 0
