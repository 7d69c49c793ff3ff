r"""PEM's noisy statistics against the authors' C++ (LibC3P) on the same draws.

The design is the DESIGN's PEM measurement: one noise-free design from LibC3P's own generator
(:func:`studies.simulate.random_design`: 40 random A, C and random X, Y, Z, n = 40), 120 draws of
Gaussian noise on B only (:data:`studies.simulate.B_ONLY`, 0.2 deg and 0.5 mm per axis), draw k
seeded ``[DESIGN_SEED, k]``. The authors' ``solveAXB_YCZ_PEM`` ran on every draw with its default
3 runs and with 1 run (the identity start only; the C++ reads ``restarts = 0`` as 1), through a
driver outside this tree; its X, Y, Z and milliseconds per draw are the fixture
``tests/fixtures/peers/pem_libc3p_noisy.npz``. Ours (:func:`baselines.pem.pem_solve`) runs on the
same draws; both are scored by their mean squared error over the Cramér–Rao bound per part
(:mod:`uncertainty.efficiency`), their failures (largest rotation error of X, Y, Z above
:data:`FAILURE_DEG`) and their median time.

Usage::

    python -m studies.peers.pem report DESIGN         # the statistics, C++ (fixture) and ours
    python -m studies.peers.pem spread DESIGN         # ours on 10 designs (the ratios' spread)
    python -m studies.peers.pem input DESIGN FILE     # the draws in the driver's text format
    python -m studies.peers.pem input DESIGN FILE --free  # its 20 noise-free designs
    python -m studies.peers.pem record FOLDER [--force]   # the fixture from the driver's outputs

DESIGN is one of :data:`DESIGNS`. ``record`` needs the driver's outputs in FOLDER, named
``DESIGN_draws_R.out`` and ``DESIGN_free_R.out`` (``drv FILE R 0``, R = 1 and 3); ``report``
and ``spread`` need only the fixture and this tree.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from baselines.pem import pem_solve
from relax.so3 import rotation_angle
from relax.units import rad_to_deg
from uncertainty.efficiency import PARTS, bound_parts, squared_errors
from uncertainty.laplace import cramer_rao_bound

from ..simulate import B_ONLY, noise_model, noisy_data, random_design

__all__ = [
    "N",
    "DRAWS",
    "DESIGN_SEED",
    "FAILURE_DEG",
    "FIXTURE",
    "design",
    "draws",
    "bound",
    "load_fixture",
    "run_ours",
    "max_rotation_error_deg",
    "statistics",
    "compare",
]

N, DRAWS, DESIGN_SEED = 40, 120, 0
#: The designs compared, name -> translation standard deviation [m] of
#: :func:`~studies.simulate.random_design`: the authors' generator (1 m), and 0.3 m, the scale
#: at which PEM's inefficiency is the issue's (PEM's residual adds metres to unitless rotation
#: entries, so its efficiency depends on the translations' scale).
DESIGNS = {"libc3p": 1.0, "t0.3": 0.3}
#: A draw fails when the largest rotation error of X, Y, Z exceeds this (degrees): about 10 times
#: the largest error of a converged draw here (0.11 deg) and 18 times Z's bound (0.055 deg RMS).
FAILURE_DEG = 1.0
FIXTURE = (
    Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "peers" / "pem_libc3p_noisy.npz"
)
#: The runs compared: 1 (identity start only) and 3 (the authors' default).
RUNS = (1, 3)
#: Noise-free designs of the identity-start check: :func:`~studies.simulate.random_design` seeds.
FREE_SEEDS = tuple(range(20))


def design(name="libc3p", seed=DESIGN_SEED):
    """The noise-free :class:`~studies.simulate.Simulation` of design ``name``."""
    return random_design(N, seed, DESIGNS[name])


def draws(name="libc3p", count=DRAWS, seed=DESIGN_SEED):
    """The first ``count`` noisy data sets (B only) of a design, draw k seeded ``[seed, k]``."""
    sim = design(name, seed)
    return [noisy_data(sim, B_ONLY, np.random.default_rng([seed, k])) for k in range(count)]


def free_designs(name="libc3p"):
    """The noise-free designs ``random_design(N, s, ...)`` for s in :data:`FREE_SEEDS`."""
    return [design(name, s) for s in FREE_SEEDS]


def bound(name="libc3p", seed=DESIGN_SEED):
    """The Cramér–Rao bound's expected squared errors (6,) in :data:`PARTS` order."""
    sim = design(name, seed)
    return bound_parts(cramer_rao_bound(sim.data.A, sim.data.C, sim.truth, noise_model(B_ONLY)))


def load_fixture(path=FIXTURE) -> dict:
    """The C++ outputs, ``meta`` (dict) and per design and runs r:

    ``<design>_XYZ_<r>`` (120, 3, 3, 4) and ``<design>_ms_<r>`` (120,) on the draws,
    ``<design>_free_XYZ_<r>``, ``<design>_free_ms_<r>`` on the noise-free designs.
    """
    with np.load(path) as f:
        out = {k: f[k] for k in f.files if k != "meta"}
        out["meta"] = json.loads(str(f["meta"]))
    return out


def run_ours(data_sets, runs, seed=0):
    """Our PEM on each data set: transforms (K, 3, 3, 4) and seconds per set (K,).

    Draw k's random starts are seeded ``[seed, k]``.
    """
    XYZ, seconds = [], []
    for k, d in enumerate(data_sets):
        t0 = time.perf_counter()
        X, Y, Z, _ = pem_solve(d.A, d.B, d.C, restarts=runs, rng=np.random.default_rng([seed, k]))
        seconds.append(time.perf_counter() - t0)
        XYZ.append(np.stack([X, Y, Z])[:, :3, :])
    return np.array(XYZ), np.array(seconds)


def _full(XYZ):
    """(..., 3, 3, 4) -> (..., 3, 4, 4) with the bottom row."""
    T = np.zeros(XYZ.shape[:-2] + (4, 4))
    T[..., :3, :] = XYZ
    T[..., 3, 3] = 1.0
    return T


def max_rotation_error_deg(XYZ, truth) -> np.ndarray:
    """Largest rotation error of X, Y, Z per draw (K,), degrees."""
    R = np.asarray(XYZ)[..., :3, :3]
    Rt = np.stack(truth)[:, :3, :3]
    return rad_to_deg(rotation_angle(np.swapaxes(R, -1, -2) @ Rt)).max(axis=-1)


def statistics(XYZ, seconds, truth, crb_parts) -> dict:
    """MSE over the bound per part (over the draws that did not fail), failures, median time.

    Parameters
    ----------
    XYZ : ndarray, shape (K, 3, 3 or 4, 4)
        Estimates of X, Y, Z per draw.
    seconds : ndarray, shape (K,)
    truth : (X, Y, Z)
    crb_parts : ndarray, shape (6,)
        :func:`bound` (one design: one bound for every draw).

    Returns
    -------
    dict
        ``ratio`` and ``ratio_se`` (6,) in :data:`PARTS` order (standard error of the mean of
        the squared errors over the bound), ``failed`` (count), ``ok`` (K,) bool, ``draws``,
        ``median_ms``.
    """
    T = _full(np.asarray(XYZ)[..., :3, :])
    ok = max_rotation_error_deg(T, truth) <= FAILURE_DEG
    sq = np.array([squared_errors(tuple(t), truth) for t in T[ok]]).reshape(-1, 6) / crb_parts
    m = len(sq)
    return {
        "ratio": sq.mean(axis=0) if m else np.full(6, np.nan),
        "ratio_se": sq.std(axis=0, ddof=1) / np.sqrt(m) if m > 1 else np.full(6, np.nan),
        "failed": int((~ok).sum()),
        "ok": ok,
        "draws": len(T),
        "median_ms": 1e3 * float(np.median(seconds)),
    }


def compare(name="libc3p", count=DRAWS, runs=RUNS, fixture=FIXTURE) -> dict:
    """Ours and the C++ on the first ``count`` draws of a design: statistics, agreement.

    Returns ``{runs: {"cpp": stats, "ours": stats, "max_diff": float}}``; ``max_diff`` is the
    largest absolute difference of X, Y, Z entries over the draws where both succeeded.
    """
    fix, sim, crb = load_fixture(fixture), design(name), bound(name)
    sets = draws(name, count)
    out = {}
    for r in runs:
        theirs = fix[f"{name}_XYZ_{r}"][:count]
        ours, seconds = run_ours(sets, r)
        cpp = statistics(theirs, 1e-3 * fix[f"{name}_ms_{r}"][:count], sim.truth, crb)
        mine = statistics(ours, seconds, sim.truth, crb)
        both = cpp["ok"] & mine["ok"]
        diff = float(np.max(np.abs(ours[both] - theirs[both]))) if both.any() else np.nan
        out[r] = {"cpp": cpp, "ours": mine, "max_diff": diff}
    return out


def free_failures(name="libc3p", fixture=FIXTURE) -> dict:
    """Failures on the noise-free designs: ``{runs: (C++ count, our count, designs)}``."""
    fix, sims = load_fixture(fixture), free_designs(name)
    out = {}
    for r in RUNS:
        ours, _ = run_ours([s.data for s in sims], r)
        errs = [
            (
                max_rotation_error_deg(_full(t[None]), s.truth)[0],
                max_rotation_error_deg(_full(o[None]), s.truth)[0],
            )
            for t, o, s in zip(fix[f"{name}_free_XYZ_{r}"], ours, sims)
        ]
        e = np.array(errs)
        out[r] = (int((e[:, 0] > FAILURE_DEG).sum()), int((e[:, 1] > FAILURE_DEG).sum()), len(sims))
    return out


def spread(name="libc3p", seeds=range(10), count=DRAWS, runs=1) -> dict:
    """Our PEM's statistics on other designs of the same generator: ``{seed: statistics}``.

    The C++ gives the same answer per draw (:func:`compare`), so this is the spread of the
    authors' figures over designs too.
    """
    out = {}
    for s in seeds:
        ours, seconds = run_ours(draws(name, count, s), runs)
        out[int(s)] = statistics(ours, seconds, design(name, s).truth, bound(name, s))
    return out


def write_input(path, data_sets):
    """The driver's input: K, then per set n and n rows of A, B, C (row-major 4x4 each)."""
    with open(path, "w") as f:
        f.write(f"{len(data_sets)}\n")
        for d in data_sets:
            f.write(f"{d.n}\n")
            for a, b, c in zip(d.A, d.B, d.C):
                f.write(
                    " ".join(f"{v:.17g}" for v in np.concatenate([a.ravel(), b.ravel(), c.ravel()]))
                )
                f.write("\n")


def _read_output(path):
    """The driver's output (``k ms`` and X, Y, Z row-major per line): ms (K,), XYZ (K, 3, 3, 4)."""
    rows = [line.split() for line in Path(path).read_text().splitlines() if line.strip()]
    ms = np.array([float(r[1]) for r in rows])
    XYZ = np.array([np.array(r[2:], dtype=float).reshape(3, 4, 4)[:, :3, :] for r in rows])
    return ms, XYZ


def record(outputs, path=FIXTURE, commit="", force=False):
    """Write the fixture from the driver's outputs.

    ``outputs`` maps ``(design, "draws" | "free", runs)`` to the path of the driver's output on
    ``input DESIGN [--free]`` run with that many runs.
    """
    path = Path(path)
    if path.exists() and not force:
        raise FileExistsError(f"{path} exists; pass force=True (--force) to overwrite it")
    arrays = {}
    for (name, kind, r), p in outputs.items():
        ms, XYZ = _read_output(p)
        expected = DRAWS if kind == "draws" else len(FREE_SEEDS)
        if len(ms) != expected:
            raise ValueError(f"Expected {expected} lines in {p}, got {len(ms)}")
        key = f"{name}_{'free_' if kind == 'free' else ''}"
        arrays[f"{key}ms_{r}"], arrays[f"{key}XYZ_{r}"] = ms, XYZ
    meta = {
        "source": "zarathustr/LibC3P c3p_accuracy_comparison/src solveAXB_YCZ_PEM"
        + (f" (commit {commit})" if commit else "")
        + ", g++ -O3, Debian libarmadillo-dev",
        "command": "drv FILE RUNS 0 (arma_rng::set_seed(0 + k) per data set k); FILE from "
        "`python -m studies.peers.pem input DESIGN [--free] FILE`",
        "data": f"studies.peers.pem.draws(DESIGN): random_design({N}, {DESIGN_SEED}, translation), "
        f"B_ONLY, {DRAWS} draws seeded [{DESIGN_SEED}, k]; free: random_design({N}, s, "
        f"translation) for s in {FREE_SEEDS[0]}..{FREE_SEEDS[-1]}, noise-free; designs "
        f"(translation m) {DESIGNS}",
    }
    np.savez_compressed(path, meta=json.dumps(meta), **arrays)


def table(result) -> list[str]:
    """Markdown rows: per runs, C++ and ours: the six ratios, failures, median ms."""
    rows = [
        "| runs | code | "
        + " | ".join(p.replace("_", " ") for p in PARTS)
        + " | failures | median ms |",
        "| --- | --- |" + " --- |" * (len(PARTS) + 2),
    ]
    for r, res in result.items():
        for who in ("cpp", "ours"):
            s = res[who]
            ratios = " | ".join(f"{v:.2f} ± {e:.2f}" for v, e in zip(s["ratio"], s["ratio_se"]))
            name = "C++" if who == "cpp" else "ours"
            rows.append(
                f"| {r} | {name} | {ratios} | {s['failed']} / {s['draws']} | {s['median_ms']:.1f} |"
            )
    return rows


def section() -> list[str]:
    """Markdown lines of the PEERS page: the statistics of both designs, C++ and ours."""
    meta = load_fixture()["meta"]
    lines = [
        f"Source: {meta['source']}. Command: `{meta['command']}`. Data: `{meta['data']}`. "
        f"Ratios: mean squared error over the Cramér–Rao bound (± its standard error) over the "
        f"draws that did not fail; a failure: a rotation error above {FAILURE_DEG:g} deg. "
        "Regenerate with `python -m studies.peers.pem report DESIGN`.",
        "",
    ]
    for name, scale in DESIGNS.items():
        result = compare(name)
        lines += [f"Design `{name}` (translations {scale:g} m):", "", *table(result), ""]
        agree = ", ".join(f"{r} run(s) {res['max_diff']:.1e}" for r, res in result.items())
        free = ", ".join(
            f"{r} run(s): C++ {c}, ours {o} of {k}" for r, (c, o, k) in free_failures(name).items()
        )
        lines += [
            f"Largest difference of an X, Y, Z entry, ours against the C++, over the draws: "
            f"{agree}. Failures on {len(FREE_SEEDS)} noise-free designs of this generator: "
            f"{free}.",
            "",
        ]
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m studies.peers.pem", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for cmd in ("report", "spread"):
        sub.add_parser(cmd).add_argument("design", choices=sorted(DESIGNS))
    p = sub.add_parser("input")
    p.add_argument("design", choices=sorted(DESIGNS))
    p.add_argument("file")
    p.add_argument("--free", action="store_true", help="the noise-free designs, not the draws")
    p.add_argument("--force", action="store_true")
    p = sub.add_parser("record")
    p.add_argument("folder", help="holds DESIGN_{draws,free}_{1,3}.out, the driver's outputs")
    p.add_argument("--commit", default="")
    p.add_argument("--force", action="store_true")
    args = ap.parse_args(argv)
    if args.cmd == "input":
        if Path(args.file).exists() and not args.force:
            ap.error(f"file {args.file} exists; pass --force to overwrite it")
        sets = [s.data for s in free_designs(args.design)] if args.free else draws(args.design)
        write_input(args.file, sets)
    elif args.cmd == "record":
        if FIXTURE.exists() and not args.force:
            ap.error(f"the fixture {FIXTURE} exists; pass --force to overwrite it")
        outputs = {
            (d, k, r): Path(args.folder) / f"{d}_{k}_{r}.out"
            for d in DESIGNS
            for k in ("draws", "free")
            for r in RUNS
        }
        record(outputs, commit=args.commit, force=True)
    elif args.cmd == "spread":
        for seed, st in spread(args.design).items():
            ratios = " ".join(f"{p}={v:.1f}" for p, v in zip(PARTS, st["ratio"]))
            print(f"design {seed}: {ratios} failed={st['failed']}/{st['draws']}")
    else:
        result = compare(args.design)
        print("\n".join(table(result)))
        for r, res in result.items():
            print(f"runs {r}: max |ours - C++| where both succeed {res['max_diff']:.2e}")
        for r, (c, o, k) in free_failures(args.design).items():
            print(f"runs {r}: failures on {k} noise-free designs: C++ {c}, ours {o}")


if __name__ == "__main__":
    main()
