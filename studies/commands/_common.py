"""Helpers shared by the subcommands: loading input files, writing outputs safely.

Every command that takes FILE reads it through :func:`load_data` (a ``.csv`` or ``.npz`` file, or a
bundled data set by name) and takes ``--init`` from :func:`add_init_argument` (default ``auto``),
so that all of them accept the same inputs.
"""

from __future__ import annotations

from pathlib import Path

from relax.io import load, load_nao
from relax.jsonio import dumps
from relax.units import deg_to_rad, mm_to_m

BUILTIN = {"nao": load_nao}


def add_data_argument(parser):
    parser.add_argument(
        "file",
        metavar="FILE",
        help="measurements (.csv or .npz, see README), or "
        + " / ".join(repr(k) for k in BUILTIN)
        + " for the bundled data",
    )


def add_init_argument(parser):
    """``--init NAME``, default ``auto`` (see :func:`relax.calibrate`)."""
    from relax.registry import AUTO, names

    parser.add_argument(
        "--init",
        default=AUTO,
        help=f"initializer: {AUTO}, {', '.join(names())} (default {AUTO}: dq where "
        "the data have a hand-eye group, else the certified sdp; the choice is printed)",
    )


#: What ``--robust`` given alone means: consensus over small subsets, then the Huber loss.
ROBUST_DEFAULT = "consensus+huber"


def add_robust_argument(parser, default=None):
    """``--robust [METHOD]``: alone it means :data:`ROBUST_DEFAULT`; ``default`` when absent."""
    from relax.robust import ROBUST

    parser.add_argument(
        "--robust",
        nargs="?",
        const=ROBUST_DEFAULT,
        default=default,
        metavar="METHOD",
        choices=ROBUST,
        help=f"robust estimation: {', '.join(ROBUST)}; alone: {ROBUST_DEFAULT} "
        f"(default {default or 'none'})",
    )


def init_line(choice):
    """One line saying which initializer ran and why (an ``init_choice`` record)."""
    if choice["requested"] != choice["used"]:
        text = f"initializer {choice['used']} ({choice['requested']}: {choice['reason']})"
    else:
        text = f"initializer {choice['used']}"
    if choice.get("options_ignored"):
        text += f"; options not used by it: {', '.join(choice['options_ignored'])}"
    return text


def add_noise_arguments(parser, help_template):
    """``--noise-B``, ``--noise-A``, ``--noise-C`` (ROT_DEG,TRANS_MM).

    ``help_template`` has a ``{what}`` field.
    """
    for src, what in (("B", "tracker"), ("A", "navigation robot"), ("C", "operation robot")):
        parser.add_argument(
            f"--noise-{src}",
            default=None,
            metavar="ROT_DEG,TRANS_MM",
            help=help_template.format(what=what),
        )


def rotation_translation(text, option):
    """An option's ``ROT_DEG,TRANS_MM`` as ``(rad, m)``; ``option`` names it in the error."""
    try:
        rot, trans = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(
            f"Expected `{option}` as ROT_DEG,TRANS_MM (two numbers), got {text!r}"
        ) from None
    return deg_to_rad(rot), mm_to_m(trans)


def noise_from_args(args):
    """The NoiseModel of --noise-A/B/C (degrees and millimetres on the command line), or None."""
    from relax.noise import NoiseModel

    pairs = {}
    for src in "ABC":
        text = getattr(args, f"noise_{src}")
        if text is None:
            continue
        pairs[src] = rotation_translation(text, f"--noise-{src}")
    if not pairs:
        return None
    if "B" not in pairs:
        raise ValueError("Expected `--noise-B` whenever `--noise-A` or `--noise-C` is given")
    return NoiseModel(**pairs)


def load_data(name):
    """A data set from a file path, or a bundled one by name (every command's FILE).

    A bundled name wins over a folder or a file of the same name (``--out nao`` of an earlier
    run): without a ``.csv`` or ``.npz`` suffix neither could be read.
    """
    if name in BUILTIN:
        return BUILTIN[name]()
    return load(name)


#: Who is held still in each held-still kind (relax.data.HELD_STILL), in a user's words.
_STILL_WORDS = {
    "A": "the navigation robot (A) held still (hand-eye group)",
    "C": "the operation robot (C) held still",
    "B": "the tool held still in the tracker (B)",
}


def data_line(file, data):
    """``nao: 298 joint measurements; 149 rows with ... held still (3 still poses); ...``."""
    from relax.data import HELD_STILL

    parts = [f"{file}: {data.n} joint measurements"]
    for kind, (sfx, _) in HELD_STILL.items():
        if data.has_held_still(kind):
            groups = getattr(data, f"{sfx}_group")
            still = "" if groups is None else f" ({len(set(groups.tolist()))} still poses)"
            rows = getattr(data, f"A_{sfx}").shape[0]
            parts.append(f"{rows} rows with {_STILL_WORDS[kind]}{still}")
    return "; ".join(parts)


def add_accept_argument(parser):
    """``--accept-inconsistent``: go on (every output marked) when the verdict is inconsistent."""
    parser.add_argument(
        "--accept-inconsistent",
        action="store_true",
        help="go on even when no X, Y, Z fits the data within plausible noise (verdict "
        "inconsistent); every output is then marked INCONSISTENT",
    )


def figures_line(cons):
    """The residual figures of a consistency record (what the verdict judges), one wording.

    Every command prints these, so that one estimate shows one median and one RMS per quantity.
    """
    of = " (median of the inliers)" if cons.get("inlier_fraction", 1.0) < 1.0 else ""
    return (
        f"median {cons['median_rotation_deg']:.4f} deg, {cons['median_translation_mm']:.4f} mm"
        f"{of}; RMS {cons['rms_rotation_deg']:.4f} deg, {cons['rms_translation_mm']:.4f} mm"
    )


#: The mark every output of an accepted inconsistent fit carries.
INCONSISTENT_MARK = "INCONSISTENT DATA: this estimate does not explain the measurements"


def refuse_or_mark(verdict, accept, estimate=None):
    """Refuse an inconsistent fit (False: the caller exits with ``verdict.exit_code``), or, with
    ``accept``, warn prominently on stderr and go on (True); any other verdict goes on.

    ``estimate``'s consistency record adds the residual figures (:func:`figures_line`).
    """
    import sys

    if verdict.verdict != "inconsistent":
        return True
    cons = None if estimate is None else estimate.diagnostics.get("consistency")
    figures = (
        f"; RMS residuals {cons['rms_rotation_deg']:.4f} deg, {cons['rms_translation_mm']:.4f} mm"
        if cons
        else ""
    )
    if not accept:
        print(
            f"axbycz: error: inconsistent data: {verdict.reasons[0]}{figures}; "
            f"pass --accept-inconsistent to go on anyway",
            file=sys.stderr,
        )
        return False
    bar = "!" * 78
    print(
        f"{bar}\nWARNING: {INCONSISTENT_MARK}: {verdict.reasons[0]}{figures}\n"
        f"  Every output of this run is marked; do not use it.\n{bar}",
        file=sys.stderr,
    )
    return True


def check_writable(path, force=False):
    """Refuse to overwrite a user's file unless ``--force``."""
    path = Path(path)
    if path.exists() and not force:
        raise ValueError(
            f"Refusing to overwrite existing {str(path)!r} (pass --force or choose another path)"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def print_json(obj):
    print(dumps(obj, indent=2))


class progress_bar:
    """A tqdm bar on stderr, shown only once the work has taken 2 s and only on a terminal.

    ``with progress_bar(total, "check") as bar: ... bar.step("what")``.
    """

    #: Seconds before the bar appears (quick runs print nothing).
    DELAY_S = 2.0

    def __init__(self, total, desc):
        self.total, self.desc = total, desc

    def __enter__(self):
        import sys

        from tqdm import tqdm

        # disable=None: off when stderr is not a terminal (pipes, logs, tests).
        self._bar = tqdm(
            total=self.total, desc=self.desc, file=sys.stderr, delay=self.DELAY_S, disable=None
        )
        return self

    def step(self, what=""):
        self._bar.set_postfix_str(what, refresh=False)
        self._bar.update(1)

    def __exit__(self, *exc):
        self._bar.close()
        return False


def certificate_line(c):
    """One line of a `--certify se3` record (`relax.sdp.se3_relax.certify_se3`, `certify_chain`)."""
    head = f"SE(3) certificate ({c['constraints']} constraints, {c['method']}): "
    values = f"(cost {c['cost']:.6g}, bound {c['bound']:.6g})"
    gap = (
        f"gap {c['gap']:.3g} within the bound's rounding {c['rounding']:.3g} {values}"
        if c["tight_by_rounding"]
        else f"relative gap {c['relative_gap']:.3g} of the cost, rounding "
        f"{c['rounding_relative']:.3g} of the cost {values}"
    )
    where = (
        f"certified optimum {c['distance_deg']:.4f} deg, {c['distance_mm']:.4f} mm from the "
        f"estimate"
    )
    if not c["tight"]:
        verdict = f"NOT certified: {c['reason']}; {gap}"
    else:
        verdict = "tight (to rounding)" if c["tight_by_rounding"] else "tight"
        basin = (
            "the estimate is in its basin"
            if c["estimate_in_basin"]
            else "the estimate is NOT in its basin (the polished point is certified, not the "
            "estimate)"
        )
        verdict = (
            f"{verdict}, {gap}; {where}, {basin} (Mahalanobis {c['basin_mahalanobis']:.3g} "
            f"against {c['basin_threshold']:.3g}, the estimate's 95 % region)"
        )
        if c["degenerate_weights"]:
            verdict += f"; degenerate weights: {c['degenerate_weights']} (the refiner's floor)"
    return f"{head}{verdict}; {1e3 * c['check_time_s']:.0f} ms"


def crb_line(crb):
    """One line of a Cramér–Rao bound report (``--crb``): RMS per unknown."""
    return "Cramér-Rao bound (RMS): " + "; ".join(
        f"{k} {v['rotation_rms_deg']:.4f} deg, {v['translation_rms_mm']:.4f} mm"
        for k, v in crb["summary"].items()
    )
