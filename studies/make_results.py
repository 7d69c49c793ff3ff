"""Regenerate ``studies/RESULTS.md``: run the comparative studies, write their figures and tables.

All of them go into one page.

``python -m studies.make_results`` runs every study of :data:`STUDIES` (the
full versions; ``--quick`` for all quick ones, ``--quick-only NAME,...`` for
some) into ``studies/results/NAME`` through the same entry point as
``axbycz study NAME``, then writes the page. Studies resume: a second run
computes only missing trials (``--fresh`` starts over).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

import pandas as pd

from relax.jsonio import dump

from . import published
from .commands.study import discover, run_one
from .runner import RECORDS

#: The studies of the page, in order.
STUDIES = (
    "paper-fig2",
    "paper-fig4-5",
    "noise",
    "basin",
    "timing",
    "real",
    "efficiency",
    "tightness",
    "relaxations",
    "coverage",
    "scramble",
    "design",
    "chains",
)
HERE = Path(__file__).resolve().parent


def _md_table(df, floatfmt="{:.4g}"):
    cols = list(df.columns)

    def fmt(v):
        return floatfmt.format(v) if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(map(str, cols)) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def _tables(name, out):
    """Markdown tables for one study's folder."""
    if name == "paper-fig2":
        s = pd.read_csv(out / "summary.csv")
        s["B rotation (deg)"] = s[["alpha_deg", "beta_deg", "gamma_deg"]].mean(axis=1)
        s["B translation (mm)"] = s[["x_mm", "y_mm", "z_mm"]].mean(axis=1)
        sizes = [n for n in (10, 30, 60, 120) if n in set(s["size"])] or sorted(set(s["size"]))
        s = s[s["size"].isin(sizes)]
        piv = s.pivot(
            index="method", columns="size", values=["B rotation (deg)", "B translation (mm)"]
        )
        piv.columns = [f"{a.split(' ')[1]} n={b}" for a, b in piv.columns]
        return (
            "Mean |α|,|β|,|γ| (deg) and |x|,|y|,|z| (mm) errors of B_cal on 100 noise-free "
            "held-out configurations, median over trials:\n\n" + _md_table(piv.reset_index())
        )
    if name == "paper-fig4-5":
        t = pd.read_csv(out / "table.csv")
        t = t[t["ok"]]
        g = (
            t.groupby(["method", "size"])
            .agg(
                rms_rotation_deg=("rotation_deg", lambda v: float((v**2).mean() ** 0.5)),
                rms_translation_mm=("translation_mm", lambda v: float((v**2).mean() ** 0.5)),
                max_translation_mm=("translation_mm", "max"),
            )
            .reset_index()
        )
        return (
            "Errors of B_cal against the noise-free B over the pool of 100 samples:\n\n"
            + _md_table(g)
        )
    if name == "noise":
        r = pd.read_csv(out / "rms.csv")
        piv = r.pivot(index="method", columns="noise", values="Y_trans_mm")
        piv.columns = [f"×{c:g}" for c in piv.columns]
        piv2 = r.pivot(index="method", columns="noise", values="X_rot_deg")
        piv2.columns = [f"×{c:g}" for c in piv2.columns]
        text = (
            "RMS error of Y's translation (mm) over trials against the noise level (rows `crb`, "
            "`crb-all`: the bounds for the joint measurements and with the hand-eye group):\n\n"
            + _md_table(piv.reset_index())
            + "\n\nRMS error of X's rotation (deg):\n\n"
            + _md_table(piv2.reset_index())
        )
        wu = out / "wu2016" / "rms.csv"
        if wu.exists():
            w = pd.read_csv(wu)
            piv = w.pivot(index="method", columns="noise", values=["X_rot_deg", "Y_trans_mm"])
            piv = piv.reindex(
                columns=[
                    (v, lv)
                    for v in ("X_rot_deg", "Y_trans_mm")
                    for lv in ("small", "medium", "big")
                ]
            )
            piv.columns = [f"{v} {lv}" for v, lv in piv.columns]
            text += (
                "\n\nWu et al. 2016's simulation (n = 30), RMS errors at its three noise levels "
                "(bounds: Gaussian noise of the same covariance):\n\n"
                + _md_table(piv.reset_index())
            )
        return text
    if name == "basin":
        return "Success rates:\n\n" + _md_table(pd.read_csv(out / "rates.csv"))
    if name == "timing":
        m = pd.read_csv(out / "median_times.csv")
        piv = 1e3 * m.pivot(index="method", columns="size", values="time_s")
        piv.columns = [f"n={c}" for c in piv.columns]
        return "Median wall time per calibration (ms), initializer plus refiner:\n\n" + _md_table(
            piv.reset_index()
        )
    if name == "real":
        return (
            "Held-out errors on the NAO data, median over the random splits of each split's "
            "median:\n\n" + _md_table(pd.read_csv(out / "summary.csv"))
        )
    if name == "efficiency":
        e = pd.read_csv(out / "efficiency.csv")
        largest = e.groupby("scenario")["size"].transform("max")  # held-b has its own n
        e = e[(e["size"] == largest) & (e["noise"] == 1.0) & (e["trials"] > e["failed"])]
        cols = [f"{k}_{p}_ratio" for k in "XYZ" for p in ("rotation", "translation")]
        t = e[["scenario", "variant"] + cols].rename(
            columns={c: c.replace("_ratio", "") for c in cols}
        )
        return (
            "Mean squared error / Cramér–Rao bound at each scenario's largest n, noise ×1 (the "
            "full "
            "table with standard errors, all n and noise levels: `efficiency.csv`):\n\n"
            + _md_table(t.sort_values(["scenario", "variant"]), "{:.3g}")
        )
    if name == "design":
        text = "`summary.csv` (the pool's default reading, 'angle', marker in view):\n\n"
        text += _md_table(pd.read_csv(out / "summary.csv"))
        if (out / "readings.csv").exists():
            text += (
                '\n\n`readings.csv`: N = 20 under each reading of "rotations within ±θ" '
                "(`studies.pools.ROTATIONS`), with and without the view filter:\n\n"
                + _md_table(pd.read_csv(out / "readings.csv"))
            )
        return text
    if name == "relaxations":
        from .catalog.relaxations import page_table

        return page_table(out)
    if name == "coverage":
        return _coverage_tables(out)
    if name == "chains":
        from .catalog.chains import page_table

        return page_table(out)
    # The other studies write their own summary table.
    for table in ("summary.csv", "efficiency.csv", "coverage.csv"):
        if (out / table).exists():
            df = pd.read_csv(out / table)
            note = f" (first 40 of {len(df)} rows)" if len(df) > 40 else ""
            return f"`{table}`{note}:\n\n" + _md_table(df.head(40))
    return ""


def _coverage_tables(out):
    """The known-noise table and, when run, the robot-noise scenarios (one row per method)."""
    text = "`coverage.csv`:\n\n" + _md_table(pd.read_csv(out / "coverage.csv"))
    robots = out / "coverage_robots.csv"
    if not robots.exists():
        return text
    r = pd.read_csv(robots)
    r["coverage"] = 100 * r["coverage"]
    keys = ["scenario", "method", "sets", "n"]
    t = r.pivot_table(index=keys, columns="part", values="coverage", sort=False).reset_index()
    ratio = r.groupby(keys, sort=False)["distance_ratio"].first().reset_index(drop=True)
    t = t[keys + list(dict.fromkeys(r["part"]))].assign(distance_ratio=ratio)
    return (
        text
        + "\n\nWith robot noise (`coverage_robots.csv`): % of 95 % intervals containing the truth, "
        "per part and unknown, and the distance ratio (mean d² / 18):\n\n" + _md_table(t, "{:.3g}")
    )


def _worker_seconds(out):
    """Total time the stored trials of a study folder took in their workers.

    Records outside the grid are included.
    """
    total = 0.0
    for path in Path(out).rglob(RECORDS):
        for line in path.read_text().splitlines():
            try:
                total += json.loads(line)["task_s"]
            except (ValueError, KeyError):
                continue
    return total


def _doc(mod):
    text = "\n\n".join((sys.modules[mod.__name__].__doc__ or "").strip().split("\n\n")[:2])
    text = re.sub(r":\w+:`~?([^`]+)`", r"`\1`", text)  # Sphinx roles -> code
    return text.replace("``", "`")


def write_page(results, page, runs):
    found, _ = discover()
    shown = results.relative_to(HERE.parent) if results.is_relative_to(HERE.parent) else results
    lines = [
        "# Comparative studies: results",
        "",
        "Regenerate this page with `python -m studies.make_results` (full versions; `--quick` for "
        "the quick ones). Each study can also be run alone with the command shown under its "
        "heading; figures carry the command that made them in their bottom-left corner. Tables are "
        f"tidy (one row per trial) in `{shown}/NAME/table.csv` and `table.parquet`.",
        "",
        "A study on a Dask cluster: `pip install 'axbycz[dask]'`, start a scheduler and workers, "
        "then `axbycz study NAME --scheduler tcp://HOST:8786` (same table as a local run; see "
        "tests/unit/studies/test_runner.py). An interrupted study resumes when run again: "
        "finished trials are kept in `NAME/trials.jsonl` (not committed here; `--fresh` starts "
        "over).",
        "",
        f"Made on a shared 2-core machine; initializers registered at the time: "
        f"{', '.join(sorted(__import__('relax').initializers()))}.",
        "",
    ]
    for name in STUDIES:
        mod = found[name]
        info = runs.get(name)
        out = results / name
        lines += [f"## `{name}`", "", _doc(mod), ""]
        if info is None or not out.exists():
            lines += ["*Not run for this page.*", ""]
            continue
        quick = " --quick" if info["quick"] else ""
        ms = "".join(f" --{k} {','.join(info[k])}" for k in ("methods", "scenarios") if info.get(k))
        lines += [
            f"Command: `axbycz study {name}{quick}{ms} --out {info['out_arg']} "
            f"--jobs {info['jobs']}` "
            f"({_worker_seconds(out) or info.get('worker_s', 0.0):.0f} s of worker time over all "
            "stored trials, some of which "
            f"may lie outside this grid; last run {info['wall_s']:.0f} s"
            + (
                f", load average {info['load_average'][0]}–{info['load_average'][1]} "
                "on the 2 shared cores"
                if "load_average" in info
                else ""
            )
            + ")."
        ]
        if info["quick"] and name != "paper-fig4-5":
            lines += [
                "",
                "**Quick version.** The full version was not run for this page (too heavy for the "
                "shared machine within its time limits); run the command without `--quick` to make "
                "it.",
            ]
        skipped = info["summary"].get("not applicable")
        if skipped:
            lines += [
                "",
                "Left out (the scenario lacks the data they need): "
                + "; ".join(f"`{k}`: {v}" for k, v in skipped.items()),
            ]
        lines += [""]
        figures = info["summary"].get("figures") or sorted(str(p) for p in out.glob("*.png"))
        for fig in figures:
            rel = Path(os.path.relpath(out / Path(fig).name, page.parent))
            lines += [
                f"![{name}: {rel.name}]({rel.as_posix()})",
                "",
                f"*{rel.name}, made by `axbycz study {name}{quick}`.*",
                "",
            ]
        lines += [_tables(name, out), "", published.page_lines(name, out), ""]
    page.write_text("\n".join(lines))
    return page


def main(argv=None):
    p = argparse.ArgumentParser(
        prog="python -m studies.make_results", description=__doc__.splitlines()[0]
    )
    p.add_argument(
        "--out", default=str(HERE / "results"), help="results folder (default studies/results)"
    )
    p.add_argument(
        "--page",
        default=str(HERE / "RESULTS.md"),
        help="the page to write (default studies/RESULTS.md)",
    )
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--quick", action="store_true", help="quick versions of every study")
    p.add_argument(
        "--quick-only", default="", help="comma-separated studies to run in their quick version"
    )
    p.add_argument(
        "--only",
        default="",
        help="comma-separated studies to (re)run; the others are read from disk",
    )
    p.add_argument("--fresh", action="store_true", help="discard stored trials first")
    p.add_argument(
        "--methods",
        default="",
        help="comma-separated initializers to run in the --only studies that take them "
        "(efficiency), keeping the other rows",
    )
    p.add_argument("--scenarios", default="", help="comma-separated scenarios, as --methods")
    p.add_argument(
        "--page-only", action="store_true", help="only rewrite the page from the results on disk"
    )
    args = p.parse_args(argv)
    results = Path(args.out)
    quick_only = {s for s in args.quick_only.split(",") if s}
    only = {s for s in args.only.split(",") if s} or set(STUDIES)
    found, _ = discover()
    runs_file = results / "runs.json"
    runs = json.loads(runs_file.read_text()) if runs_file.exists() else {}
    for name in STUDIES:
        if name not in only or args.page_only:
            continue
        quick = args.quick or name in quick_only
        out = results / name
        if args.fresh and (out / RECORDS).exists():
            (out / RECORDS).unlink()
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        jobs = (
            1 if name == "timing" else args.jobs
        )  # timings from parallel workers would share the cores
        methods = [m for m in args.methods.split(",") if m]
        scenarios = [m for m in args.scenarios.split(",") if m]
        summary = run_one(
            found[name], out, quick=quick, seed=0, jobs=jobs, methods=methods, scenarios=scenarios
        )
        runs[name] = {
            "quick": quick,
            "jobs": jobs,
            "wall_s": time.perf_counter() - t0,
            "summary": summary,
            "out_arg": os.path.relpath(results),
            "load_average": [round(load0, 1), round(os.getloadavg()[0], 1)],
            # trials.jsonl is not committed: the page reads the worker time from here without it
            "worker_s": round(_worker_seconds(out), 1),
            **({"methods": methods} if methods else {}),
            **({"scenarios": scenarios} if scenarios else {}),
        }
        results.mkdir(parents=True, exist_ok=True)
        dump(runs, runs_file, indent=1)
        print(f"{name}: {runs[name]['wall_s']:.0f} s", flush=True)
    print(f"wrote {write_page(results, Path(args.page), runs)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
