r"""Held-still structure found in the data: rows over which one measured transform stays put.

A file written as "one row per measurement" often holds, untagged, the groups recorded with one
robot held still (Ma et al.'s layout: the navigation robot still for a while, then the operation
robot). Such rows are valid joint measurements, but the initializers that solve a hand-eye
problem from a held-still group (``dq``, ``prob1``, ...) only see them when they are tagged, and
the motion checks count them as motions. :func:`detect_held_still` finds runs of consecutive rows
over which A, B or C stays within a stated repeatability; :func:`tag_held_still` adds them to the
data set as held-still groups.

Tagged rows leave the joint rows (held-still rows are measurements of the refiner too), except
where too few joint rows would remain: then they stay joint rows as well, as in the bundled NAO
data (whose joint file is its held-still rows), so that the initializers that need joint rows
still have them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..data import HELD_STILL, CalibrationData
from ..units import deg_to_rad, m_to_mm, rad_to_deg

__all__ = [
    "StillRun",
    "detect_held_still",
    "tag_held_still",
    "REPEATABILITY",
    "MIN_ROWS",
    "MIN_JOINT",
    "rigidity",
    "rigidity_sentence",
    "RIGID_DEG",
]

#: Default repeatability (rotation rad, translation m) within which a held-still pose stays:
#: 0.01 deg and 0.1 mm, an industrial robot's encoders at rest.
REPEATABILITY = (float(deg_to_rad(0.01)), 1e-4)
#: Fewest consecutive rows that make a held-still group.
MIN_ROWS = 5
#: Fewest joint rows left when tagged rows leave the joint rows (else they stay joint rows too).
MIN_JOINT = 10
#: A run's poses may spread this many repeatabilities from its first (slow drift is motion).
_SPREAD = 2.0
#: A held-still run's two moving streams are one rigid chain when the angles between their rows
#: differ by at most this much (median, degrees): three times the plausible rotation noise of
#: :data:`relax.diagnostics.PLAUSIBLE_NOISE` (1 deg per axis).
RIGID_DEG = 3.0
#: The two streams that move while one is held still, and which robot each is, in words.
_MOVING = {"A": ("C", "B"), "C": ("A", "B"), "B": ("A", "C")}
#: Who is held still, in words.
_WHO = {"A": "robot 1 (A)", "C": "robot 2 (C)", "B": "the tool in the tracker (B)"}


@dataclass(frozen=True)
class StillRun:
    """Rows ``start`` to ``stop - 1`` of the joint measurements, over which ``kind`` stays put.

    Attributes
    ----------
    kind : {"A", "B", "C"}
        The measurement held still (as in :data:`relax.data.HELD_STILL`).
    start, stop : int
        The rows, 0-based, ``stop`` exclusive.
    rotation_deg, translation_mm : float
        Largest deviation of a row's pose from the run's first.
    """

    kind: str
    start: int
    stop: int
    rotation_deg: float
    translation_mm: float

    @property
    def rows(self) -> int:
        return self.stop - self.start

    def describe(self, label=None) -> str:
        """One line: which rows, who is still, to what precision, and the group label."""
        tag = f", tagged {label}" if label else ""
        return (
            f"rows {self.start}-{self.stop - 1}: {_WHO[self.kind]} held still (within "
            f"{self.rotation_deg:.2g} deg, {self.translation_mm:.2g} mm){tag}"
        )

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "start": self.start,
            "stop": self.stop,
            "rows": self.rows,
            "rotation_deg": self.rotation_deg,
            "translation_mm": self.translation_mm,
        }


def _angles(R1, R2):
    """Rotation angles (rad) between rotation stacks (k, 3, 3), accurate for small angles."""
    d = np.linalg.norm(R1 - R2, axis=(-2, -1)) / (2.0 * np.sqrt(2.0))
    return 2.0 * np.arcsin(np.clip(d, 0.0, 1.0))


def _runs(still, min_rows):
    """``(start, stop)`` of the runs of rows joined by ``still`` links (n - 1,), >= min_rows."""
    edge = np.diff(np.concatenate([[0], still.astype(int), [0]]))
    starts, stops = np.flatnonzero(edge == 1), np.flatnonzero(edge == -1)
    # A run of k links joins k + 1 rows.
    return [(int(a), int(b) + 1) for a, b in zip(starts, stops) if b + 1 - a >= min_rows]


def detect_held_still(data, repeatability=REPEATABILITY, min_rows=MIN_ROWS) -> list[StillRun]:
    """Runs of consecutive joint rows over which A, B or C stays within ``repeatability``.

    Two consecutive rows are linked when the transform moved less than ``repeatability`` between
    them; a run of at least ``min_rows`` linked rows whose poses also stay within twice the
    repeatability of its first (slow drift is motion) is a held-still run. A run over most of
    which the other robot is still too is one pose measured again, not a held-still group, and
    is left out.

    Parameters
    ----------
    data : CalibrationData
    repeatability : (float, float)
        Rotation (rad) and translation (m).
    min_rows : int

    Returns
    -------
    list of StillRun
        Ordered by first row, then kind.
    """
    rep = np.asarray(repeatability, dtype=float)
    if rep.shape != (2,) or not np.all(rep > 0):
        raise ValueError(
            f"Expected `repeatability` as two positive numbers (rad, m), got {repeatability!r}"
        )
    if int(min_rows) < 2:
        raise ValueError(f"Expected `min_rows` >= 2, got {min_rows}")
    links = {}
    for kind in "ABC":
        T = getattr(data, kind)
        rot = _angles(T[1:, :3, :3], T[:-1, :3, :3])
        tr = np.linalg.norm(T[1:, :3, 3] - T[:-1, :3, 3], axis=1)
        links[kind] = (rot <= rep[0]) & (tr <= rep[1])
    out = []
    for kind in "ABC":
        T = getattr(data, kind)
        other = {"A": "C", "C": "A"}.get(kind)
        for a, b in _runs(links[kind], int(min_rows)):
            # The other robot may pause now and then while this one is still; still together over
            # most of the run, they are one pose measured again.
            if other and links[other][a : b - 1].mean() > 0.5:
                continue
            rot = _angles(T[a:b, :3, :3], T[a, :3, :3])
            tr = np.linalg.norm(T[a:b, :3, 3] - T[a, :3, 3], axis=1)
            if rot.max() > _SPREAD * rep[0] or tr.max() > _SPREAD * rep[1]:
                continue
            out.append(StillRun(kind, a, b, float(rad_to_deg(rot.max())), float(m_to_mm(tr.max()))))
    return sorted(out, key=lambda r: (r.start, r.kind))


def tag_held_still(
    data, runs, min_joint=MIN_JOINT
) -> tuple[CalibrationData, list[tuple[StillRun, str]]]:
    """``data`` with ``runs`` made held-still groups.

    The tagged rows leave the joint rows (held-still rows are measurements of the refiner, the
    information and the posterior all the same, :meth:`relax.data.CalibrationData.measurements`)
    unless fewer than ``min_joint`` joint rows would remain; then they stay joint rows too, as in
    the bundled NAO data (copies are counted once). Runs of a kind the data set already has a
    group of are left alone (the data set states its held-still structure already).

    Returns
    -------
    data : CalibrationData
        A new data set (``data`` itself when nothing was tagged).
    tagged : list of (StillRun, str)
        Each run added and its CSV group label (``hand_eye:0``, ...).
    """
    tagged, fields = [], {}
    moved = np.zeros(data.n, dtype=bool)
    for kind in "ABC":
        mine = [r for r in runs if r.kind == kind]
        if not mine or data.has_held_still(kind):
            continue
        sfx, label = HELD_STILL[kind]
        rows = np.concatenate([np.arange(r.start, r.stop) for r in mine])
        moved[rows] = True
        group = np.concatenate([np.full(r.rows, k) for k, r in enumerate(mine)])
        fields.update({f"{m}_{sfx}": getattr(data, m)[rows] for m in "ABC"})
        fields[f"{sfx}_group"] = group
        tagged += [(r, f"{label}:{k}") for k, r in enumerate(mine)]
    if not fields:
        return data, []
    if np.count_nonzero(~moved) >= min_joint:
        fields.update({m: getattr(data, m)[~moved] for m in "ABC"})
    return replace(data, metadata=dict(data.metadata), **fields), tagged


def rigidity(data, run, max_lag=3) -> dict:
    r"""How far a held-still run's two moving streams are from one rigid chain.

    With A held still, :math:`C_j^{-1} C_i = Z\,(B_j^{-1} B_i)\,Z^{-1}`; with C held still,
    :math:`A_i^{-1} A_j = X\,(B_i B_j^{-1})\,X^{-1}`; with B held still, the motions of A and C
    are conjugate likewise. So the rotation angle between two rows of one moving stream equals
    the other's, whatever X, Y, Z are, with any stream inverted, the robots exchanged or B at any
    scale: only the pairing of rows changes it. The angles of every pair of rows are compared,
    with the second stream paired up to ``max_lag`` rows late or early, the best lag kept.

    Parameters
    ----------
    data : CalibrationData
    run : StillRun
    max_lag : int

    Returns
    -------
    dict
        ``moving`` (the two streams), ``motion_deg`` (median angle between two rows of the
        first), ``mismatch_deg`` (median absolute difference of the two streams' angles),
        ``largest_deg`` (its largest), ``lag`` (at which the smallest median came) and ``rigid``
        (``mismatch_deg <= RIGID_DEG``).
    """
    p_name, q_name = _MOVING[run.kind]
    P, Q = (getattr(data, m)[run.start : run.stop, :3, :3] for m in (p_name, q_name))
    m, best = len(P), None
    for k in range(-int(max_lag), int(max_lag) + 1):
        p, q = (P[: m - k], Q[k:]) if k >= 0 else (P[-k:], Q[: m + k])
        if len(p) < 3:
            continue
        i, j = np.triu_indices(len(p), 1)
        a = rad_to_deg(_angles(p[i], p[j]))
        d = np.abs(a - rad_to_deg(_angles(q[i], q[j])))
        here = (float(np.median(d)), k, float(np.median(a)), float(d.max()))
        if best is None or here[0] < best[0]:
            best = here
    if best is None:
        return {"moving": p_name + q_name, "rigid": True}
    mis, lag, motion, largest = best
    return {
        "moving": p_name + q_name,
        "motion_deg": motion,
        "mismatch_deg": mis,
        "largest_deg": largest,
        "lag": lag,
        "rigid": mis <= RIGID_DEG,
    }


def rigidity_sentence(run) -> str:
    """What a run that is not one rigid chain leaves unexplained, in words: ``run`` a
    :meth:`StillRun.to_dict` with its :func:`rigidity` under ``"rigidity"``."""
    rec = run["rigidity"]
    p, q = rec["moving"]
    return (
        f"rows {run['start']}-{run['stop'] - 1} ({_WHO[run['kind']]} held still): the angles "
        f"between rows of {p} (median {rec['motion_deg']:.3g} deg) and of {q} differ by "
        f"{rec['mismatch_deg']:.3g} deg median (up to {rec['largest_deg']:.3g} deg); no "
        "convention, exchange or scale changes these angles and no lag up to 3 rows removes it, "
        f"so {p} and {q} are not one rigid chain there (a marker not rigid with the flange the "
        "robot reports, the wrong link or tool frame, or rows out of order)"
    )
