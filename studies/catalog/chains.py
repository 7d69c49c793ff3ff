r"""Chains: every closed chain's mean squared error over its Cramér–Rao bound, beside OpenCV.

Per chain (``"A X B = Y"``, ``"A X = Y B"``, ``"A X = X B"``, ``"A X B Y = Z C W D"`` and, for
reference, ``"A X B = Y C Z"``), noise level and set (:func:`studies.chain_sim.draw_chain`: a
random design, n = 30, camera 0.1 deg / 0.5 mm and robot 0.02 deg / 0.1 mm per axis times the
level), each method's mean squared error per unknown and part (rotation, translation) over the
mean trace of the matching block of the Cramér–Rao bound (the Fisher information at the truth
under the simulated noise, from the chain kernel's Jacobian and ``stream_covariances``): 1 is an
efficient estimator. Beside ours, OpenCV's ``calibrateHandEye`` and
``calibrateRobotWorldHandEye`` on the chains they solve.

The ratio, with :math:`e_k` the geodesic angle [rad] or translation error [m] of set *k* and
:math:`S_k` the block of its bound (:func:`studies.chain_sim.chain_bound`),

.. math::

    \frac{\tfrac1N\sum_k e_k^2}{\tfrac1N\sum_k \operatorname{tr} S_k}.

Methods: ``ours`` (``relax.calibrate(data, chain=...)`` as a user calls
it: ``auto`` initializer, ML with the measured stream's scales profiled and the others exact),
``ours-known-noise`` (the ML given every stream's simulated scales), ``linear`` (the closed form
alone), and OpenCV's ``calibrateHandEye`` (Tsai, Park, Horaud, Andreff, Daniilidis: X of the
eye-in-hand chain from every pair of poses) and ``calibrateRobotWorldHandEye`` (Shah, Li) on the
chains they solve (:mod:`studies.peers.opencv`). For ``"A X B = Y C Z"`` ``ours`` is the
default pipeline (``relax.calibrate(CalibrationData(A, B, C))``).

The certificate columns (``cert_tight``, ``cert_gap``) hold relax's SE(3) certificate of the
``ours`` estimate where relax offers one for the chain at run time (:func:`certifier`:
``relax.sdp.se3_relax.certify_se3`` for ``"A X B = Y C Z"``, ``certify_chain(data, chain,
estimate)`` of ``relax.sdp.chain_certify`` for the others once it exists); otherwise ``n/a``.

Files under ``out``: ``chains.csv`` (one row per chain, method, size and noise level:
``<U>_<part>_ratio`` and ``_se``, trials, failures, the initializer used, median time,
certificate tightness), ``table.csv`` (every trial) and ``chains.png``.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

import relax
from relax.chain import ChainData

from ..chain_sim import bound_traces, chain_bound, draw_chain, squared_errors
from ..peers import opencv
from ..runner import Study, run_study, write_table
from . import _plots

NAME = "chains"
HELP = "every closed chain's MSE over the Cramér-Rao bound per unknown, beside OpenCV's methods"

__all__ = [
    "CHAINS",
    "METHODS",
    "UNKNOWNS",
    "certifier",
    "trial",
    "summarize",
    "page_table",
    "run",
]

#: The chains of the study, the dual-robot one last (the reference).
CHAINS = ("A X B = Y", "A X = Y B", "A X = X B", "A X B Y = Z C W D", "A X B = Y C Z")
#: Ours first, then OpenCV's.
METHODS = ("ours", "ours-known-noise", "linear") + opencv.METHODS
#: Every unknown's column prefix.
UNKNOWNS = ("X", "Y", "Z", "W")
PARTS = ("rotation", "translation")
DEFAULT = "A X B = Y C Z"
#: The grids of the full version: 100 sets at noise x1, 30 at x0.25 and x4 (a task's seed is its
#: cell's, so the blocks share one folder of records).
FULL = (
    {"sizes": (30,), "noise_levels": (1.0,), "trials": 100},
    {"sizes": (30,), "noise_levels": (0.25, 4.0), "trials": 30},
)
QUICK = ({"sizes": (30,), "noise_levels": (1.0,), "trials": 6},)


def certifier(chain):
    """relax's certificate of a ``chain`` estimate, or None where relax offers none.

    Returns a function ``(draw, estimate) -> (tight: bool, relative_gap: float)``.
    """
    if chain == DEFAULT:
        from relax.sdp.se3_relax import certify_se3

        def default(draw, est):
            out = certify_se3(_calibration_data(draw), est)
            return bool(out["tight"]), float(out["relative_gap"])

        return default
    fn = _chain_certificate()
    if fn is None:
        return None

    def other(draw, est):
        out = fn(ChainData(draw.streams), draw.chain, est)
        return bool(out["tight"]), float(out["relative_gap"])

    return other


def _chain_certificate():
    """``certify_chain(data, chain, estimate)`` where relax has it (``relax.sdp.chain_certify``,
    or exported by ``relax.chain``), else None."""
    import importlib

    fn = getattr(relax.chain, "certify_chain", None)
    if fn is not None:
        return fn
    try:
        return importlib.import_module("relax.sdp.chain_certify").certify_chain
    except (ImportError, AttributeError):
        return None


def _calibration_data(draw):
    from relax.data import CalibrationData

    return CalibrationData(*(draw.streams[s] for s in "ABC"))


def _ours(draw, method):
    """(unknowns dict, initializer used, estimate) of our methods."""
    chain = draw.chain
    if chain.equation == DEFAULT:
        if method != "ours" and method != "ours-known-noise":
            return None
        from relax.noise import NoiseModel

        kw = {}
        if method == "ours-known-noise":
            kw["noise"] = NoiseModel(**{s: draw.scales[s] for s in "ABC"})
        est = relax.calibrate(_calibration_data(draw), **kw)
        return dict(zip("XYZ", est.transforms)), est.diagnostics["init_choice"]["used"], est
    if method == "linear":
        est = relax.calibrate(draw.streams, chain=chain.equation, init="linear", refine=False)
        return est.unknowns, "linear", est
    noise = dict(draw.scales) if method == "ours-known-noise" else None
    est = relax.calibrate(draw.streams, chain=chain.equation, noise=noise)
    return est.unknowns, est.diagnostics["init_choice"]["used"], est


def trial(config, rng) -> list[dict]:
    """One row: method ``config["method"]`` on chain ``config["scenario"]``'s draw (no row
    where the method does not solve the chain)."""
    equation, method = config["scenario"], config["method"]
    if method in opencv.METHODS and not opencv.applies(equation, method):
        return []
    if equation == DEFAULT and method == "linear":
        return []
    draw = draw_chain(equation, int(config["size"]), float(config["noise"]), rng)
    names = draw.chain.unknowns
    bound = bound_traces(chain_bound(draw.chain, draw.truth_stack, draw.clean, draw.scales), names)
    row = {"init": None, "failed": False, "cert_tight": None, "cert_gap": None}
    t0 = time.process_time()
    est = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a fallback or convergence warning is in the row
            if method in opencv.METHODS:
                unknowns, row["init"] = opencv.solve(equation, draw.streams, method), method
            else:
                unknowns, row["init"], est = _ours(draw, method)
    except (ValueError, np.linalg.LinAlgError) as exc:  # a failure is a result (a rate)
        unknowns, row["failed"], row["error"] = None, True, str(exc).splitlines()[0]
    row["time_s"] = time.process_time() - t0
    errors = squared_errors(unknowns, draw.truth, names)
    for u in names:
        for k, part in enumerate(PARTS):
            row[f"{u}_{part}_sq"] = errors[u][k]
            row[f"{u}_{part}_bound"] = bound[u][k]
    cert = certifier(equation) if method == "ours" and est is not None else None
    if cert is not None and config.get("certify", True):
        try:
            row["cert_tight"], row["cert_gap"] = cert(draw, est)
        except ValueError as exc:  # a chain its lift does not serve: said, not a crash
            row["cert_error"] = str(exc).splitlines()[0]
    return [row]


def _ratio(g, u, part):
    e = g.get(f"{u}_{part}_sq")
    b = g.get(f"{u}_{part}_bound")
    if e is None or b is None:
        return np.nan, np.nan
    ok = np.isfinite(e.to_numpy(float))
    e, b = e.to_numpy(float)[ok], b.to_numpy(float)[ok]
    if len(e) < 2:
        return np.nan, np.nan
    r = e.mean() / b.mean()
    return r, np.std(e - r * b, ddof=1) / np.sqrt(len(e)) / b.mean()


def summarize(table):
    """One row per chain, method, size and noise level (module docstring)."""
    import pandas as pd

    out = []
    keys = ["scenario", "method", "size", "noise"]
    for key, g in table.groupby(keys, sort=False):
        failed = g["failed"].astype(bool)
        ok = g[~failed]
        r = dict(zip(["chain", "method", "size", "noise"], key))
        r["trials"], r["failed"] = len(g), int(failed.sum())
        inits = ok["init"].dropna()
        r["init"] = "/".join(sorted(set(inits))) if len(inits) else ""
        for u in UNKNOWNS:
            for part in PARTS:
                r[f"{u}_{part}_ratio"], r[f"{u}_{part}_ratio_se"] = _ratio(ok, u, part)
        r["time_ms"] = 1e3 * float(ok["time_s"].median()) if len(ok) else np.nan
        tight = ok["cert_tight"].dropna() if "cert_tight" in ok else []
        r["cert_tight_pct"] = f"{100 * np.mean(tight.astype(bool)):.0f}" if len(tight) else "n/a"
        gap = ok["cert_gap"].dropna() if "cert_gap" in ok else []
        r["cert_gap_median"] = f"{np.median(gap.astype(float)):.1e}" if len(gap) else "n/a"
        out.append(r)
    s = pd.DataFrame(out)
    order = {c: i for i, c in enumerate(CHAINS)}
    rank = {m: i for i, m in enumerate(METHODS)}
    s = s.assign(_c=s["chain"].map(order), _m=s["method"].map(rank))
    s = s.sort_values(["_c", "noise", "size", "_m"]).drop(columns=["_c", "_m"])
    return s.dropna(axis=1, how="all").reset_index(drop=True)


def _md(df):
    def fmt(v):
        if isinstance(v, float):
            return "–" if not np.isfinite(v) else f"{v:.2f}"
        return str(v)

    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in df.itertuples(index=False)]
    return "\n".join(lines)


def page_table(out) -> str:
    """Markdown for the results page: every method at noise ×1, then ours across noise levels."""
    import pandas as pd

    s = pd.read_csv(Path(out) / "chains.csv", keep_default_na=False, na_values=[""])
    ratio = [f"{u}_{p}_ratio" for u in UNKNOWNS for p in PARTS if f"{u}_{p}_ratio" in s]
    names = {
        c: c[:-6].replace("_rotation", " rot").replace("_translation", " trans") for c in ratio
    }
    keep = ["chain", "method", "init"] + ratio + ["failed", "time_ms", "cert_tight_pct"]
    at1 = s[s["noise"] == 1.0][keep].rename(columns=names)
    ours = s[s["method"].isin(["ours", "ours-known-noise"])]
    ours = ours[
        ["chain", "method", "noise", "trials"] + ratio + ["cert_tight_pct", "cert_gap_median"]
    ]
    n = "n = " + ", ".join(str(v) for v in sorted(set(s["size"])))
    return (
        f"Mean squared error over the Cramér–Rao bound per unknown and part at noise ×1 ({n}; "
        f"{int(s['trials'].max())} sets per cell; – where a method does not give that unknown; "
        "`time_ms` the median CPU time; `cert_tight_pct` the % of sets relax's certificate "
        "called tight, n/a where relax has none for the chain):\n\n"
        + _md(at1.rename(columns={"cert_tight_pct": "cert tight %"}))
        + "\n\n"
        + _opencv_note(s[s["noise"] == 1.0])
        + "\n\nOurs across the noise levels:\n\n"
        + _md(ours.rename(columns=names))
    )


def _opencv_note(s) -> str:
    """Ours against the best OpenCV method per unknown and part (MSE and RMS-error ratios)."""
    out = []
    for chain in ("A X B = Y", "A X = Y B"):
        g = s[s["chain"] == chain].set_index("method")
        cv = g[g.index.str.startswith("opencv-")]
        for mine in ("ours", "ours-known-noise"):
            if mine not in g.index:
                continue
            parts = []
            for col in [c for c in g.columns if c.endswith("_ratio") and c[:1] in UNKNOWNS]:
                vals = cv[col].dropna()
                if vals.empty or not np.isfinite(g.loc[mine, col]):
                    continue
                r = g.loc[mine, col] / vals.min()
                part = col[:-6].replace("_", " ")
                parts.append(f"{part} {r:.2f} (RMS {np.sqrt(r):.2f}; best {vals.idxmin()[7:]})")
            if parts:
                out.append(
                    f"`{chain}`, {mine}: MSE over the best OpenCV method's, " + "; ".join(parts)
                )
    return ". ".join(out) + "." if out else ""


def _plot(summary, path, command):
    """One panel per chain at noise x1: each method's ratio per unknown and part (log scale)."""
    plt = _plots.pyplot()
    s = summary[summary["noise"] == 1.0]
    chains = [c for c in CHAINS if c in set(s["chain"])]
    fig, axes = plt.subplots(1, len(chains), figsize=(4.2 * len(chains), 4.2), squeeze=False)
    for ax, c in zip(axes[0], chains):
        g = s[(s["chain"] == c) & (s["size"] == s[s["chain"] == c]["size"].max())]
        cols = [
            f"{u}_{p}_ratio"
            for u in UNKNOWNS
            for p in PARTS
            if f"{u}_{p}_ratio" in g and g[f"{u}_{p}_ratio"].notna().any()
        ]
        x = np.arange(len(cols))
        width = 0.8 / max(len(g), 1)
        for j, row in enumerate(g.itertuples(index=False)):
            vals = [getattr(row, col) for col in cols]
            # one colour per method in every panel (the legend is the figure's)
            colour = plt.cm.tab10(METHODS.index(row.method) % 10)
            ax.bar(x + j * width, vals, width, label=row.method, color=colour)
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_yscale("log")
        ax.set_xticks(x + 0.4 - width / 2, [col[:-6].replace("_", " ") for col in cols])
        ax.tick_params(axis="x", labelrotation=60, labelsize=7)
        ax.set_title(c, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    axes[0, 0].set_ylabel("MSE / Cramér–Rao bound (noise ×1)")
    handles = {}
    for ax in axes[0]:
        for h, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, h)
    order = [m for m in METHODS if m in handles]
    fig.legend([handles[m] for m in order], order, fontsize=7, loc="upper center", ncol=len(order))
    fig.tight_layout(rect=(0, 0.04, 1, 0.92))
    return str(_plots.save(fig, path, command))


def study(quick=False, seed=0, methods=None, scenarios=None, grid=None, certify=True):
    """The :class:`~studies.runner.Study` of one grid (``grid``, default the first block of
    :data:`QUICK` or :data:`FULL`)."""
    g = dict(grid or (QUICK if quick else FULL)[0])
    for key, given, known in (("methods", methods, METHODS), ("scenarios", scenarios, CHAINS)):
        unknown = [v for v in (given or ()) if v not in known]
        if unknown:
            raise ValueError(
                f"Expected `{key}` among {', '.join(known)}, got {', '.join(map(repr, unknown))}"
            )
    return Study(
        name=NAME,
        trial=trial,
        scenarios=tuple(scenarios or CHAINS),
        methods=tuple(methods or METHODS),
        sizes=g["sizes"],
        noise_levels=g["noise_levels"],
        trials=g["trials"],
        seed=seed,
        params={"certify": certify},
    )


def run(
    out,
    quick=False,
    seed=0,
    jobs=1,
    scheduler=None,
    progress=True,
    methods=None,
    scenarios=None,
    grid=None,
    certify=True,
) -> dict:
    """Run the study (each block of its grid); write ``table.csv`` (every trial), ``chains.csv`` and
    ``chains.png`` under ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    import pandas as pd

    blocks = [grid] if grid is not None else (QUICK if quick else FULL)
    table = pd.concat(
        [
            run_study(
                study(quick, seed, methods, scenarios, g, certify),
                out,
                jobs=jobs,
                scheduler=scheduler,
                progress=progress,
            )
            for g in blocks
        ],
        ignore_index=True,
    )
    write_table(table, out / "table")  # every block (run_study wrote the last one alone)
    summary = summarize(table)
    summary.to_csv(out / "chains.csv", index=False)
    fig = _plot(summary, out / "chains.png", _plots.study_command(NAME, quick))
    at1 = summary[summary["noise"] == 1.0]
    head = {}
    for c, g in at1.groupby("chain", sort=False):
        head[c] = {
            r["method"]: {
                k[:-6]: round(float(r[k]), 2)
                for k in r.index
                if k.endswith("_ratio") and np.isfinite(r[k])
            }
            for _, r in g.iterrows()
        }
    return {
        "tasks": int(len(table)),
        "failed": int(table["failed"].astype(bool).sum()),
        "figures": [fig],
        "table": str(out / "chains.csv"),
        "MSE/CRB at noise x1": head,
    }
