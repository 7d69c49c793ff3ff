"""``axbycz posterior FILE``: sample the posterior over X, Y, Z with emcee."""

from __future__ import annotations

import numpy as np

from ._common import (
    add_data_argument,
    add_init_argument,
    add_noise_arguments,
    check_writable,
    init_line,
    load_data,
    noise_from_args,
    print_json,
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
        "known {what} noise, per-axis standard deviations (default: B's scales unknown "
        "and sampled, A and C exact)",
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


def add_arguments(p):
    add_sampler_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--samples",
        default=None,
        metavar="OUT.npz",
        help="write the posterior draws: arrays X, Y, Z of shape (S, 4, 4), delta (S, 18)",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing --samples file")


def sample(args):
    """The data set and its posterior from the parsed arguments."""
    from uncertainty.posterior import sample_posterior

    data = load_data(args.file)
    post = sample_posterior(
        data,
        noise=noise_from_args(args),
        sample_noise=args.sample_noise,
        walkers=args.walkers,
        max_steps=args.max_steps,
        rng=args.seed,
        progress=args.progress,
        backend=args.hdf5,
        resume=args.resume,
        init=args.init,
    )
    return data, post


def run(args):
    if args.samples is not None:
        if not str(args.samples).endswith(".npz"):
            raise ValueError(f"Expected `--samples` to name a .npz file, got {args.samples!r}")
        path = check_writable(args.samples, args.force)
    data, post = sample(args)
    if args.samples is not None:
        X, Y, Z = post.transforms
        extra = {} if post.noise_samples is None else {"sigma_B": post.noise_samples}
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
        out = post.summary()
        if args.samples is not None:
            out["samples_file"] = str(path)
        print_json(out)
        return 0
    print(f"{data!r}  estimate={post.estimate.method}  noise={post.mode}")
    if "init_choice" in post.estimate.diagnostics:
        print(init_line(post.estimate.diagnostics["init_choice"]))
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
        print(
            f"B noise (median, per axis): {nb['sigma_rotation_deg'][1]:.4f} deg, "
            f"{nb['sigma_translation_mm'][1]:.4f} mm"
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
