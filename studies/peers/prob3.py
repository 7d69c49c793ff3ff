r"""Ma et al.'s Prob1 / Prob3 against the authors' MATLAB (under GNU Octave) on simulated groups.

The data sets are :func:`studies.scramble.simulate_held_still` with one A-fixed and one C-fixed
group of 40 rows each (the input ``axbyczProb3`` takes), noise-free and with Table 2's B noise
times a factor (:data:`CASES`). The MATLAB (ruansp/axbycz_calibration: ``axbyczProb1`` on the
first row of each held-still transform, then ``axbyczProb3`` from its answer, as the authors'
``main_NAO_data_analysis.m``) runs outside this tree on ``.mat`` files this module writes;
its X, Y, Z, seconds and iteration counts are the fixture
``tests/fixtures/peers/prob3_octave_sim.json``.

Why the noisy cases differ by 7e-6 to 1.5e-4, not 1e-6: the MATLAB stops ``axbyczProb3`` (and
its ``meanCov``) at a step or residual norm below ``tol = 1e-5``. Measured on a copy outside the
tree with that threshold changed (2026-12-17): ``meanCov``'s at 1e-12 alone leaves every Prob3
result as it was (7.6e-6, 7.2e-6, 1.5e-4 from ours where finite); both at 1e-12 make the
iteration run to its 500-step cap and return NaN on all eight noisy cases (noise-free: 3e-15).
So the finite MATLAB results are stopped iterates of an iteration that does not settle below
~1e-5; ours has the smaller cost of the stacked equations on each of them (tested).

Usage::

    python -m studies.peers.prob3 input FOLDER        # FOLDER/CASE.mat and FOLDER/run.m
    octave -q --no-gui FOLDER/run.m > FOLDER/out.txt  # outside the tree, the peer on the path
    python -m studies.peers.prob3 record FOLDER/out.txt [--force]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np

from relax.jsonio import dumps

from ..scramble import simulate_held_still
from ..simulate import TABLE2, Noise

__all__ = [
    "CASES",
    "FIXTURE",
    "ROWS",
    "case_data",
    "write_inputs",
    "parse_output",
    "record",
    "load_fixture",
    "compare",
    "section",
]

#: Rows per held-still group.
ROWS = 40
#: name -> (factor on Table 2's B noise, 0 for noise-free; seed of the simulation).
CASES = {
    **{f"free_{s}": (0.0, s) for s in range(4)},
    **{f"bx{f:g}_{s}": (f, s) for f in (1e-3, 1e-2, 1e-1, 1.0) for s in range(2)},
}
FIXTURE = (
    Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "peers" / "prob3_octave_sim.json"
)
_PEER = "ruansp+axbycz_calibration"


def case_data(name):
    """The :class:`~studies.simulate.Simulation` of one case of :data:`CASES`."""
    factor, seed = CASES[name]
    noise = Noise() if factor == 0 else Noise(B=TABLE2.B).scaled(factor)
    return simulate_held_still(m=ROWS, groups=1, kinds=("A", "C"), noise=noise, rng=seed)


def _groups(data):
    """(A1, B1, C1, A2, B2, C2) as 4x4xm arrays: the A-fixed then the C-fixed group."""
    ((_, A1, B1, C1),) = data.held_still("A")
    ((_, A2, B2, C2),) = data.held_still("C")
    return [np.moveaxis(T, 0, -1) for T in (A1, B1, C1, A2, B2, C2)]


_SCRIPT = """\
peer = '{peer}';
addpath([peer '/util']); addpath([peer '/solvers']); addpath([peer '/shim']);
cases = {{{cases}}};
for k = 1:numel(cases)
  load(['{folder}/' cases{{k}} '.mat']);
  tic; [X1,Y1,Z1] = axbyczProb1(A1(:,:,1), B1, C1, A2, B2, C2(:,:,1), 0, 0, 0); t1 = toc;
  tic;
  try
    [X3,Y3,Z3,num] = axbyczProb3({{A1}}, {{B1}}, {{C1}}, {{A2}}, {{B2}}, {{C2}}, X1, Y1, Z1);
  catch
    X3 = nan(4); Y3 = X3; Z3 = X3; num = -1;
  end
  t3 = toc;
  printf('%s PROB1 %.6f 0', cases{{k}}, t1); printf(' %.17g', [X1' Y1' Z1']); printf('\\n');
  printf('%s PROB3 %.6f %d', cases{{k}}, t3, num); printf(' %.17g', [X3' Y3' Z3']); printf('\\n');
  fflush(stdout);
end
"""


def write_inputs(folder, peer=f"/tmp/peers/{_PEER}"):
    """Write ``folder/CASE.mat`` for every case and ``folder/run.m`` (the Octave driver)."""
    from scipy.io import savemat

    folder = Path(folder).resolve()
    folder.mkdir(parents=True, exist_ok=True)
    for name in CASES:
        arrays = _groups(case_data(name).data)
        savemat(folder / f"{name}.mat", dict(zip(("A1", "B1", "C1", "A2", "B2", "C2"), arrays)))
    cases = ", ".join(f"'{n}'" for n in CASES)
    (folder / "run.m").write_text(_SCRIPT.format(peer=peer, cases=cases, folder=folder))


def parse_output(path) -> dict:
    """The driver's lines ``CASE PROB1|PROB3 seconds iterations X' Y' Z'`` -> fixture dict.

    MATLAB prints ``[X' Y' Z']`` column by column, i.e. each transform row-major.
    """
    out = {}
    for line in Path(path).read_text().splitlines():
        v = line.split()
        if len(v) != 52 or v[1] not in ("PROB1", "PROB3"):
            continue
        T = np.array(v[4:], dtype=float).reshape(3, 4, 4)
        finite = bool(np.isfinite(T).all())
        out.setdefault(v[0], {})[v[1].lower()] = {
            "seconds": float(v[2]),
            "iterations": int(v[3]),
            "finite": finite,
            "XYZ": T[:, :3, :].tolist() if finite else None,
        }
    return out


def record(output, path=FIXTURE, force=False):
    """Write the fixture from the driver's output (every case must be there)."""
    path = Path(path)
    if path.exists() and not force:
        raise FileExistsError(f"{path} exists; pass force=True (--force) to overwrite it")
    cases = parse_output(output)
    missing = [n for n in CASES if n not in cases or len(cases[n]) != 2]
    if missing:
        raise ValueError(
            f"Expected PROB1 and PROB3 lines for every case in {output}, missing {missing}"
        )
    try:
        commit = subprocess.run(
            ["git", "-C", f"/tmp/peers/{_PEER}", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    fix = {
        "source": f"ruansp/axbycz_calibration (commit {commit}) solvers/axbyczProb1.m, "
        "axbyczProb3.m under GNU Octave 7.3",
        "command": "python -m studies.peers.prob3 input FOLDER; octave -q --no-gui FOLDER/run.m",
        "data": f"studies.peers.prob3.case_data(CASE): simulate_held_still(m={ROWS}, groups=1, "
        "kinds=('A', 'C'), noise=Noise(B=TABLE2.B).scaled(factor), rng=seed)",
        "cases": {n: {"factor": CASES[n][0], "seed": CASES[n][1], **cases[n]} for n in CASES},
    }
    path.write_text(dumps(fix, indent=1) + "\n")


def load_fixture(path=FIXTURE) -> dict:
    """The recorded MATLAB outputs (see :func:`record`)."""
    return json.loads(Path(path).read_text())


def _max_error(T, truth):
    return float(np.max(np.abs(np.asarray(T)[:, :3, :] - np.stack(truth)[:, :3, :])))


def compare(fixture=FIXTURE, names=None) -> dict:
    """Ours against the MATLAB per case: ``{case: {method: row}}``, method ``prob1``/``prob3``.

    A row has ``finite`` (the MATLAB's), ``iterations``, ``diff`` (largest absolute difference
    of the X, Y, Z entries, NaN where the MATLAB is not finite), ``matlab_error`` and
    ``ours_error`` (largest absolute entry error against the truth), ``matlab_s``, ``ours_s``.
    """
    from baselines.ma2018 import prob1_initializer, prob3_initializer

    fix = load_fixture(fixture)["cases"]
    out = {}
    for name in names or CASES:
        sim = case_data(name)
        out[name] = {}
        for method, fn in (("prob1", prob1_initializer), ("prob3", prob3_initializer)):
            t0 = time.perf_counter()
            ours = np.stack(fn(sim.data).transforms)
            took = time.perf_counter() - t0
            ref = fix[name][method]
            theirs = np.array(ref["XYZ"]) if ref["finite"] else None
            out[name][method] = {
                "finite": ref["finite"],
                "iterations": ref["iterations"],
                "diff": np.nan if theirs is None else float(np.max(np.abs(ours[:, :3] - theirs))),
                "matlab_error": np.nan if theirs is None else _max_error(theirs, sim.truth),
                "ours_error": _max_error(ours, sim.truth),
                "matlab_s": ref["seconds"],
                "ours_s": took,
            }
    return out


def section(result=None) -> list[str]:
    """Markdown lines of the PEERS page: one row per case and method."""
    result = compare() if result is None else result
    fix = load_fixture()
    rows = [
        f"Source: {fix['source']}. Data: `{fix['data']}`. Command: `{fix['command']}`.",
        "",
        "| case (B noise x Table 2, seed) | method | MATLAB finite (iterations) | max abs "
        "difference MATLAB vs ours | max abs error vs truth MATLAB / ours | MATLAB s | ours ms |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, per in result.items():
        f, seed = CASES[name]
        for method, r in per.items():
            it = f" ({r['iterations']})" if method == "prob3" else ""
            rows.append(
                f"| x{f:g}, {seed} | {method} | {'yes' if r['finite'] else 'no'}{it} "
                f"| {r['diff']:.1e} | {r['matlab_error']:.1e} / {r['ours_error']:.1e} "
                f"| {r['matlab_s']:.1f} | {1e3 * r['ours_s']:.0f} |"
            )
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m studies.peers.prob3", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("input").add_argument("folder")
    p = sub.add_parser("record")
    p.add_argument("output")
    p.add_argument("--force", action="store_true")
    args = ap.parse_args(argv)
    if args.cmd == "input":
        write_inputs(args.folder)
    else:
        if FIXTURE.exists() and not args.force:
            ap.error(f"the fixture {FIXTURE} exists; pass --force to overwrite it")
        record(args.output, force=True)


if __name__ == "__main__":
    main()
