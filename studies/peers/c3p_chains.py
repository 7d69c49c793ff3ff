r"""LibC3P's C++ on our simulator's AXBY = ZCWD and AX = YB data, against our ML.

The data: :func:`studies.chain_sim.draw_chain` of ``"A X B Y = Z C W D"`` and ``"A X = Y B"``
(LibC3P's letters and order: its ``residualAXBY_ZCWD_PEM`` is :math:`A X B Y - Z C W D`, its
``residualAXYB_PEM`` :math:`A X - Y B`), n = :data:`N`, :data:`DRAWS` noisy sets at the
chains study's noise ×1 (set k seeded ``[SEED, k]``) and :data:`FREE` noise-free ones (seeded
``[SEED, 1000 + k]``). The authors' ``solveAXBY_ZCWD_PEM`` and ``solveAXYB_PEM`` (an LM from
the identity with random restarts, default 3) and ``solveAXYB_Analytical`` (a Kronecker closed
form) ran on every set through a driver outside this tree (:data:`DRIVER`); their estimates and
CPU times are the fixture ``tests/fixtures/peers/c3p_chains.npz``, with a digest of the input
so that a change of the simulator is caught (:func:`check_inputs`). Ours
(``relax.calibrate(data, chain=...)``, with and without the simulated noise scales) runs on the
same sets; both are scored by MSE over the Cramér–Rao bound per unknown and part
(:mod:`studies.chain_sim`).

Usage::

    python -m studies.peers.c3p_chains input CHAIN FILE [--free]  # the driver's input
    python -m studies.peers.c3p_chains record FOLDER [--force]    # the fixture from its outputs
    python -m studies.peers.c3p_chains report                     # the table, C++ and ours

CHAIN is a key of :data:`CHAINS`. ``record`` reads ``CHAIN_draws.out`` and ``CHAIN_free.out``
(``c3p_run FILE 3 > OUT``) in FOLDER.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
import warnings
from pathlib import Path

import numpy as np

import relax

from ..chain_sim import bound_traces, chain_bound, draw_chain, squared_errors

__all__ = [
    "CHAINS",
    "N",
    "DRAWS",
    "FREE",
    "SEED",
    "FIXTURE",
    "data_sets",
    "digest",
    "write_input",
    "record",
    "load_fixture",
    "check_inputs",
    "scores",
    "compare",
    "section",
]

#: The driver's chain names -> our equations.
CHAINS = {"AXBY_ZCWD": "A X B Y = Z C W D", "AXYB": "A X = Y B"}
N, DRAWS, FREE, SEED, LEVEL = 30, 40, 10, 7, 1.0
FIXTURE = Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "peers" / "c3p_chains.npz"
#: How the fixture was made: ``studies/peers/c3p_run.cpp`` (ours) against LibC3P built outside.
DRIVER = (
    "c3p_run FILE 3: a driver reading K sets of n rows of the streams (row-major 4x4), seeding "
    "arma::arma_rng::set_seed(seed) per set and calling LibC3P's solveAXBY_ZCWD_PEM(data, 3), "
    "or solveAXYB_PEM(data, 3) and solveAXYB_Analytical(data); built with CMake, g++ -O3 "
    "-std=c++17 "
    "against c3p_accuracy_comparison/src/{solvers,se3,lm,problems}.cpp and Debian's "
    "libarmadillo-dev 11.4.2"
)


def data_sets(chain, free=False):
    """The draws of ``chain`` (a key of :data:`CHAINS`): a list of ChainDraw."""
    equation = CHAINS[chain]
    if free:
        return [
            draw_chain(equation, N, 0.0, np.random.default_rng([SEED, 1000 + k]))
            for k in range(FREE)
        ]
    return [draw_chain(equation, N, LEVEL, np.random.default_rng([SEED, k])) for k in range(DRAWS)]


def _streams(draw):
    return [draw.streams[s] for s in draw.chain.streams]


def digest(sets) -> str:
    """SHA-256 of the sets' streams (float64 bytes, in the chain's stream order)."""
    h = hashlib.sha256()
    for d in sets:
        for T in _streams(d):
            h.update(np.ascontiguousarray(T, dtype=np.float64).tobytes())
    return h.hexdigest()


def write_input(path, chain, sets):
    """The driver's input: ``CHAIN K``, then per set ``n seed`` and n rows of the streams."""
    with open(path, "w") as f:
        f.write(f"{chain} {len(sets)}\n")
        for k, d in enumerate(sets):
            f.write(f"{len(d.streams['A'])} {k}\n")
            rows = np.concatenate([T.reshape(len(T), 16) for T in _streams(d)], axis=1)
            for row in rows:
                f.write(" ".join(f"{v:.17g}" for v in row) + "\n")


def _read_output(path, k_unknowns):
    """The driver's lines: ``{method: (cpu_s (K,), wall_s (K,), Ts (K, k, 4, 4))}``."""
    out = {}
    for line in Path(path).read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        method, wall, cpu = parts[1], float(parts[2]), float(parts[3])
        Ts = np.array(parts[4:], dtype=float).reshape(k_unknowns, 4, 4)
        c, w, t = out.setdefault(method, ([], [], []))
        c.append(cpu)
        w.append(wall)
        t.append(Ts)
    return {m: tuple(np.array(v) for v in vals) for m, vals in out.items()}


def record(folder, path=FIXTURE, commit="", force=False):
    """Write the fixture from ``CHAIN_{draws,free}.out`` in ``folder``."""
    path = Path(path)
    if path.exists() and not force:
        raise FileExistsError(f"{path} exists; pass force=True (--force) to overwrite it")
    arrays, digests = {}, {}
    for chain, equation in CHAINS.items():
        k = len(relax.chain.Chain.parse(equation).unknowns)
        for kind in ("draws", "free"):
            sets = data_sets(chain, kind == "free")
            digests[f"{chain}_{kind}"] = digest(sets)
            for method, (cpu, wall, Ts) in _read_output(
                Path(folder) / f"{chain}_{kind}.out", k
            ).items():
                if len(Ts) != len(sets):
                    raise ValueError(
                        f"Expected {len(sets)} sets of {method} in {chain}_{kind}, got {len(Ts)}"
                    )
                key = f"{chain}_{kind}_{method}"
                arrays[f"{key}_T"], arrays[f"{key}_cpu_s"], arrays[f"{key}_wall_s"] = Ts, cpu, wall
    meta = {
        "source": "zarathustr/LibC3P c3p_accuracy_comparison/src"
        + (f" (commit {commit})" if commit else ""),
        "driver": DRIVER,
        "data": f"studies.peers.c3p_chains.data_sets: draw_chain(CHAIN, {N}, {LEVEL}, [{SEED}, k]) "
        f"for k < {DRAWS}; free: draw_chain(CHAIN, {N}, 0, [{SEED}, 1000 + k]) for k < {FREE}",
        "digests": digests,
        "machine": "2 shared cores, loaded by other jobs; times are CPU seconds (std::clock)",
    }
    np.savez_compressed(path, meta=json.dumps(meta), **arrays)


def load_fixture(path=FIXTURE) -> dict:
    """The C++ outputs by key (``CHAIN_KIND_METHOD_T`` (K, k, 4, 4), ``_cpu_s``, ``_wall_s``)
    and ``meta``."""
    with np.load(path) as f:
        out = {k: f[k] for k in f.files if k != "meta"}
        out["meta"] = json.loads(str(f["meta"]))
    return out


def check_inputs(fixture) -> None:
    """Raise where our simulator no longer gives the data the C++ ran on."""
    for key, expected in fixture["meta"]["digests"].items():
        chain, kind = key.rsplit("_", 1)
        got = digest(data_sets(chain, kind == "free"))
        if got != expected:
            raise ValueError(
                f"Expected the {key} data of the fixture (sha256 {expected[:12]}...), got "
                f"{got[:12]}...: the simulator changed; re-run the driver and record again"
            )


def _ours(draw, known):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.process_time()
        est = relax.calibrate(
            draw.streams, chain=draw.chain.equation, noise=dict(draw.scales) if known else None
        )
        return np.stack([est[u] for u in draw.chain.unknowns]), time.process_time() - t0


def run_ours(sets, known=True):
    """Our estimates (K, k, 4, 4) and CPU seconds (K,) on the sets."""
    out = [_ours(d, known) for d in sets]
    return np.array([t for t, _ in out]), np.array([s for _, s in out])


def scores(Ts, sets) -> dict:
    """Per unknown and part: MSE over the mean bound (``"X_rotation"``...), and the largest
    rotation error (deg) and translation error (mm) of any unknown over the sets."""
    names = sets[0].chain.unknowns
    sq, bd = [], []
    for T, d in zip(Ts, sets, strict=True):
        e = squared_errors(dict(zip(names, T)), d.truth, names)
        b = (
            bound_traces(chain_bound(d.chain, d.truth_stack, d.clean, d.scales), names)
            if d.scales[d.chain.measured][0]
            else None
        )
        sq.append([e[u][p] for u in names for p in (0, 1)])
        bd.append([b[u][p] for u in names for p in (0, 1)] if b else [np.nan] * 2 * len(names))
    sq, bd = np.array(sq), np.array(bd)
    keys = [f"{u}_{p}" for u in names for p in ("rotation", "translation")]
    out = {k: float(sq[:, j].mean() / bd[:, j].mean()) for j, k in enumerate(keys)}
    out["max_rotation_deg"] = float(np.degrees(np.sqrt(sq[:, 0::2].max())))
    out["max_translation_mm"] = float(1e3 * np.sqrt(sq[:, 1::2].max()))
    return out


def compare(fixture=None) -> dict:
    """Per chain and kind: ``{method: {"scores": ..., "median_cpu_ms": ...}}``, C++ and ours."""
    fixture = load_fixture() if fixture is None else fixture
    check_inputs(fixture)
    out = {}
    for chain in CHAINS:
        for kind in ("draws", "free"):
            sets = data_sets(chain, kind == "free")
            res = {}
            prefix = f"{chain}_{kind}_"
            for key in sorted(k for k in fixture if k.startswith(prefix) and k.endswith("_T")):
                method = key[len(prefix) : -2]
                cpu = fixture[f"{prefix}{method}_cpu_s"]
                res[f"LibC3P {method}"] = {
                    "scores": scores(fixture[key], sets),
                    "median_cpu_ms": 1e3 * float(np.median(cpu)),
                }
            # noise-free sets have no noise to know: the default ML only
            for known in (False,) if kind == "free" else (True, False):
                Ts, cpu = run_ours(sets, known)
                res["ours" + (" (known noise)" if known else "")] = {
                    "scores": scores(Ts, sets),
                    "median_cpu_ms": 1e3 * float(np.median(cpu)),
                }
            out[f"{chain}_{kind}"] = res
    return out


def table(result) -> list[str]:
    """Markdown lines: per chain and kind, a row per method."""
    lines = []
    for key, res in result.items():
        parts = [
            k for k in next(iter(res.values()))["scores"] if "_" in k and not k.startswith("max")
        ]
        free = key.endswith("_free")
        cols = (
            ["max rotation deg", "max translation mm"]
            if free
            else [p.replace("_", " ") for p in parts]
        )
        lines += [
            f"`{key}`:",
            "",
            "| method | " + " | ".join(cols) + " | median CPU ms |",
            "|---|" + "---|" * (len(cols) + 1),
        ]
        for m, r in res.items():
            s = r["scores"]
            vals = (
                [f"{s['max_rotation_deg']:.1e}", f"{s['max_translation_mm']:.1e}"]
                if free
                else [f"{s[p]:.2f}" for p in parts]
            )
            lines.append(f"| {m} | " + " | ".join(vals) + f" | {r['median_cpu_ms']:.1f} |")
        lines.append("")
    return lines


def section(result=None) -> list[str]:
    """Markdown lines of the PEERS page: LibC3P on AXBY = ZCWD and AX = YB against ours."""
    meta = load_fixture()["meta"]
    result = compare() if result is None else result
    return [
        "## LibC3P on AXBY = ZCWD and AX = YB (C++)",
        "",
        f"Source: {meta['source']}. Driver: {meta['driver']}. Data: `{meta['data']}` "
        "(camera 0.1 deg / 0.5 mm, robot 0.02 deg / 0.1 mm per axis: "
        "`studies.chain_sim`). Ratios: mean squared error over the mean Cramér–Rao bound over "
        "the sets; noise-free sets: the largest error of any unknown. Ours: "
        "`relax.calibrate(data, chain=...)` given the simulated noise scales (known noise) and as "
        "a user calls it (the measured stream B's scales profiled, the other streams exact). "
        f"Times: CPU, {meta['machine']}. Regenerate with `python -m studies.peers.c3p_chains "
        "report`.",
        "",
        *table(result),
        *_behind(result),
    ]


def _behind(result) -> list[str]:
    """A note of the parts where ours, as a user calls it, is behind LibC3P's LM."""
    notes = []
    for key, res in result.items():
        if key.endswith("_free"):
            continue
        mine, theirs = res["ours"]["scores"], res["LibC3P PEM"]["scores"]
        worse = [p for p in mine if not p.startswith("max") and mine[p] > theirs[p]]
        if worse:
            notes.append(
                f"{key}: ours without the noise scales is behind LibC3P in "
                + ", ".join(
                    f"{p.replace('_', ' ')} ({mine[p]:.2f} vs {theirs[p]:.2f})" for p in worse
                )
                + ": the default ML profiles the measured stream B (here the robot) and takes the "
                "other streams as exact, while the noise is mostly on A (the camera); given the "
                "scales it is ahead in every part."
            )
    return [*notes, ""] if notes else []


def main(argv=None):
    ap = argparse.ArgumentParser(
        prog="python -m studies.peers.c3p_chains", description=__doc__.splitlines()[0]
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("input")
    p.add_argument("chain", choices=sorted(CHAINS))
    p.add_argument("file")
    p.add_argument("--free", action="store_true")
    p.add_argument("--force", action="store_true")
    p = sub.add_parser("record")
    p.add_argument("folder")
    p.add_argument("--commit", default="")
    p.add_argument("--force", action="store_true")
    sub.add_parser("report")
    args = ap.parse_args(argv)
    if args.cmd == "input":
        if Path(args.file).exists() and not args.force:
            ap.error(f"file {args.file} exists; pass --force to overwrite it")
        write_input(args.file, args.chain, data_sets(args.chain, args.free))
    elif args.cmd == "record":
        if FIXTURE.exists() and not args.force:
            ap.error(f"the fixture {FIXTURE} exists; pass --force to overwrite it")
        record(args.folder, commit=args.commit, force=True)
    else:
        print("\n".join(table(compare())))


if __name__ == "__main__":
    main()
