"""Write studies/PEERS.md: the authors' implementations against ours on the same data.

The authors' numbers are the fixtures in ``tests/fixtures/peers`` (recorded from LibC3P's C++
and Ma's MATLAB under octave, outside this tree; how is said on the page); this script reruns
ours on the same data sets and writes the comparison. Refreshing the fixtures needs the fetched
peers; writing the page does not.

Usage: ``python -m studies.peers.page [--out studies/PEERS.md] [--force]``
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import relax
from baselines.kronecker import kronecker_initializer
from baselines.ma2018 import prob1_initializer, prob3_initializer
from baselines.pem import pem_solve
from baselines.sui2023 import closed_form_rotors, consistent_signs, katyusha_rotors, sui_initializer
from relax.metrics import b_errors, summarize_b_errors
from relax.quaternion import quaternion_from_matrix
from relax.residuals import frobenius_residuals
from relax.so3 import rotation_angle
from relax.units import rad_to_deg
from studies.peers import c3p_chains, pem, prob3, sui_paper
from studies.simulate import TABLE2, Noise, simulate

FIXTURES = Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "peers"


def _rotation_errors_deg(T, truth):
    """Largest rotation error of X, Y, Z (degrees), T and truth of shape (3, 3|4, 4)."""
    R, Rt = np.asarray(T)[:, :3, :3], np.asarray(truth)[:, :3, :3]
    return float(np.max(rad_to_deg(rotation_angle(np.swapaxes(R, -1, -2) @ Rt))))


def _pem_rows():
    fix = json.loads((FIXTURES / "pem_libc3p.json").read_text())
    rows = []
    for kind, design in fix["designs"].items():
        noise = Noise() if kind == "free" else Noise(B=TABLE2.B)
        sims = [simulate(n=40, m=0, noise=noise, rng=s) for s in design["seeds"]]
        for runs in (1, 3):
            ref = design[f"restarts_{runs}"]
            ours_ms, diffs, err_c, err_o = [], [], [], []
            for sim, XYZ in zip(sims, ref["XYZ"]):
                t0 = time.perf_counter()
                X, Y, Z, _ = pem_solve(sim.data.A, sim.data.B, sim.data.C, restarts=runs, rng=0)
                ours_ms.append(1e3 * (time.perf_counter() - t0))
                diffs.append(np.max(np.abs(np.stack([X, Y, Z])[:, :3] - np.array(XYZ))))
                err_c.append(_rotation_errors_deg(XYZ, sim.truth))
                err_o.append(_rotation_errors_deg([X, Y, Z], sim.truth))
            rows.append(
                f"| pem, {runs} run{'s' if runs > 1 else ''} | {design['data']}, "
                f"{len(sims)} sets | {np.median(ref['ms']):.1f} | {np.median(ours_ms):.1f} "
                f"| {sum(e > 1 for e in err_c)} / {sum(e > 1 for e in err_o)} "
                f"| {np.median(err_c):.4f} / {np.median(err_o):.4f} | {max(diffs):.1e} |"
            )
    return fix, rows


def _prob_rows():
    fix = json.loads((FIXTURES / "prob3_octave_nao.json").read_text())
    d = relax.load_nao()

    def cost(T):
        return float(np.sum(frobenius_residuals(d.A, d.B, d.C, *T)[0] ** 2))

    t0 = time.perf_counter()
    p1 = prob1_initializer(d, groups_A=[0], groups_C=[0])
    t1 = time.perf_counter()
    p3 = prob3_initializer(d)
    t3 = time.perf_counter()
    theirs = [np.array(T) for T in fix["prob1"]["XYZ"]]
    rows = [
        f"| prob1 | NAO | {1e3 * fix['prob1']['seconds']:.0f} | {1e3 * (t1 - t0):.0f} "
        f"| chordal cost {cost(theirs):.3g} / {cost(p1.transforms):.3g} |",
        f"| prob3 | NAO | {1e3 * fix['prob3']['seconds']:.0f} | {1e3 * (t3 - t1):.0f} "
        f"| MATLAB: {'finite' if fix['prob3']['finite'] else 'NaN'} after "
        f"{fix['prob3']['iterations']} iterations; ours: chordal cost {cost(p3.transforms):.3g} |",
    ]
    return fix, rows


#: Runs per cell of the Sui & Ding comparison (theirs: 1000).
SUI_RUNS = {30: 200, 270: 200}


def _triple(v):
    return ", ".join(f"{x:.2f}" for x in v)


def _sui_accuracy_rows():
    rows = []
    for level, cells in sui_paper.PAPER_FIGURES.items():
        for n, (p_rot, p_trans) in cells.items():
            runs = SUI_RUNS[n]
            s_rot, s_trans, _, dropped = sui_paper.accuracy(
                lambda d: sui_initializer(d, rng=0), n, level, runs
            )
            k_rot, k_trans, _, _ = sui_paper.accuracy(kronecker_initializer, n, level, runs)
            rows.append(
                f"| {level} deg, {level} mm | {n} | {runs} | {_triple(p_rot)} | {_triple(s_rot)} "
                f"| {_triple(k_rot)} | {_triple(p_trans)} | {_triple(s_trans)} "
                f"| {_triple(k_trans)} | {dropped} |"
            )
    return rows


def _cpu_ms(f, *args, repeats=7, **kwargs):
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        f(*args, **kwargs)
        times.append(time.process_time() - t0)
    return 1e3 * float(np.median(times))


def _sui_time_rows():
    rows = []
    for n, theirs in sui_paper.PAPER_RUNTIME_MS["Proposed"].items():
        d = sui_paper.simulate_sui(n, 0.5, n)
        a, b, c = (quaternion_from_matrix(T[:, :3, :3]) for T in (d.A, d.B, d.C))
        b = consistent_signs(a, b, c, np.random.default_rng(0))
        start = closed_form_rotors(a, b, c)
        iteration = _cpu_ms(katyusha_rotors, a, b, c, start, 100, 0)
        whole = _cpu_ms(sui_initializer, d, rng=0)
        kron = _cpu_ms(kronecker_initializer, d)
        rows.append(
            f"| {n} | {theirs:.2f} | {sui_paper.PAPER_RUNTIME_MS['Wang'][n]:.2f} "
            f"| {iteration:.1f} | {whole:.1f} | {kron:.2f} |"
        )
    return rows


def _sui_nao_line():
    d = relax.load_nao()
    est = sui_initializer(d, rng=0)
    s = summarize_b_errors(b_errors(d.A, d.B, d.C, *est.transforms))
    return (
        f"On the NAO data ({d.n} measurements), `sui_initializer(load_nao(), rng=0)` alone: "
        f"median B residual {s['median_rotation_deg']:.3f} deg / "
        f"{s['median_translation_mm']:.2f} mm (from the authors' closed-form start; LibC3P's "
        "re-implementation, started from its Wu, broke down there, issue 16)."
    )


def _sui_section():
    return [
        "## Sui & Ding 2023 (Julia, GC_DualRobot: not runnable here)",
        "",
        "Julia is not installed on these machines, so `sui` is compared with the paper's own "
        f"plotted figures: {sui_paper.SOURCE}. The design is rebuilt in "
        "`studies/peers/sui_paper.py` "
        "(two UR10 arms, joints uniform in [-pi, pi], their X, Y, Z, fixed-magnitude noise on A, "
        "B and C, mean error over the runs without those above 0.2 rad or 0.2 m). Their values "
        "are read off the PNGs at the red markers' centres (to about 0.05 at 0.5, 0.2 at 1.8). "
        "Command: `studies.peers.sui_paper.accuracy(lambda d: sui_initializer(d, rng=0), n, level, "
        "runs)` and the same with `kronecker_initializer`, seeds `[0, k]`, k < runs.",
        "",
        "| noise | n | runs | paper X, Y, Z rotation 1e-3 rad | sui | kron | paper X, Y, Z "
        "translation mm | sui | kron | dropped (sui) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        *_sui_accuracy_rows(),
        "",
        "Their Fig. 8 times 100 iterations alone, in Julia, against Wang et al.'s iterative "
        "solver (the README's '~4.5x faster'); this toolkit has Wang's closed-form step (`kron`), "
        "not that iteration, so the ratio itself is not reproduced. Ours: CPU ms, one process, "
        "median of 7 (`katyusha_rotors(..., iterations=100)`, then the whole `sui_initializer` "
        "call with its sign search, and `kronecker_initializer`), on `simulate_sui(n, 0.5, n)`.",
        "",
        "| n | paper Proposed ms (100 its) | paper Wang ms (100 its) | ours sui 100 its ms "
        "| ours sui whole call ms | ours kron ms |",
        "| --- | --- | --- | --- | --- | --- |",
        *_sui_time_rows(),
        "",
        _sui_nao_line(),
        "",
    ]


def render():
    """The page's Markdown text."""
    pfix, prow = _pem_rows()
    mfix, mrow = _prob_rows()
    return "\n".join(
        [
            "# The authors' implementations against ours",
            "",
            "Written by `python -m studies.peers.page` from the fixtures in `tests/fixtures/peers` "
            "(the authors' outputs) and fresh runs of ours on the same data. Times: the "
            "authors' when recorded, ours when the page was written, on a 2-core machine "
            "shared with other jobs (compare orders of magnitude only).",
            "",
            "## PEM (LibC3P C++)",
            "",
            f"Source: {pfix['source']}. Command: `{pfix['command']}`. The driver reads K "
            "sets of n rows (A, B, C row-major), calls `arma::arma_rng::set_seed(seed + k)` and "
            "`solveAXB_YCZ_PEM(data, restarts)` and prints X, Y, Z and the milliseconds; built "
            "with `g++ -O3 -std=c++17 -Isrc drv.cpp src/{solvers,se3,lm,problems}.cpp "
            "-larmadillo`.",
            "",
            "| method | data | C++ ms (median) | ours ms (median) | failures > 1 deg C++ / ours "
            "| median max rotation error deg C++ / ours | max abs difference C++ vs ours |",
            "| --- | --- | --- | --- | --- | --- | --- |",
            *prow,
            "",
            "From the identity the schedule is deterministic, so one run agrees with the C++ "
            "entry by entry; with restarts the random starts differ (Armadillo's stream vs "
            "numpy's) and the comparable numbers are the failure counts.",
            "",
            "## PEM on noisy draws: efficiency against the C++",
            "",
            *pem.section(),
            *c3p_chains.section(),
            "## Prob1 / Prob3 (Ma et al., MATLAB under octave)",
            "",
            f"Source: {mfix['source']}. Command: `{mfix['command']}`.",
            "",
            "| method | data | MATLAB ms | ours ms | accuracy (MATLAB / ours) |",
            "| --- | --- | --- | --- | --- |",
            *mrow,
            "",
            "On simulated held-still groups (`python -m studies.peers.prob3`):",
            "",
            *prob3.section(),
            "",
            *_sui_section(),
        ]
    )


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m studies.peers.page", description=__doc__)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "PEERS.md"))
    ap.add_argument("--force", action="store_true", help="overwrite an existing page")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out.exists() and not args.force:
        ap.error(f"--out {out} exists; pass --force to overwrite it")
    out.write_text(render())
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
