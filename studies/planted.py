"""Planted mistakes: does ``axbycz repair`` undo what users get wrong in their files?

Each mistake of :data:`MISTAKES` is planted in a clean data set (simulated draws of
:func:`studies.simulate.simulated_set`, or the bundled NAO data) as a user's file would hold it;
:func:`trial` repairs it (:func:`relax.repair_data`), calibrates the repaired set and
the clean one (:func:`relax.calibrate`, default options) and compares their median residuals.
:func:`rates` counts the trials within ``tolerance`` (10 %) of the clean set's medians.

Held-still groups are simulated with the held-still robot's pose read once and written on every
row (:func:`held_still_set`), as a robot's encoders report a pose at rest; the other streams keep
their noise.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import replace

import numpy as np

from relax import calibrate
from relax.data import HELD_STILL, CalibrationData
from relax.io import load_nao
from relax.repair import repair_data
from relax.se3 import inverse_transform
from relax.units import deg_to_rad, mm_to_m

from .simulate import ABC, simulate, simulated_set

__all__ = ["MISTAKES", "plant", "untag", "held_still_set", "trial", "rates", "NAO_REPEATABILITY"]

#: The planted mistakes, by name.
MISTAKES = (
    "clean",
    "A inverted",
    "B inverted",
    "C inverted",
    "robots exchanged",
    "B x1000",
    "B x0.01",
    "A one row late",
    "B one row late",
    "C one row late",
    "held still untagged",
)
#: The NAO robots' repeatability as its held-still groups show it (largest deviation within a
#: group 0.28 deg and 1.08 mm): what a user of those data states for ``--repeatability``.
NAO_REPEATABILITY = (float(deg_to_rad(0.3)), float(mm_to_m(1.5)))


def _streams(data, f):
    """``data`` with ``f(A, B, C) -> (A, B, C)`` on the joint rows and on each held-still group."""
    kw = {}
    for kind, (sfx, _) in HELD_STILL.items():
        if data.has_held_still(kind):
            kw.update(zip((f"A_{sfx}", f"B_{sfx}", f"C_{sfx}"), f(*_group(data, sfx))))
    A, B, C = f(data.A, data.B, data.C)
    return replace(data, A=A, B=B, C=C, metadata=dict(data.metadata), **kw)


def _group(data, sfx):
    return tuple(getattr(data, f"{m}_{sfx}") for m in "ABC")


def _scaled(T, s):
    T = np.array(T)
    T[:, :3, 3] *= s
    return T


def untag(data) -> CalibrationData:
    """``data`` as a file that does not say which rows are held still: all rows joint.

    Held-still rows already among the joint rows (as in the NAO data) are not repeated; the
    others are written first, as Ma et al.'s layout has them.
    """
    seen = {_key(row) for row in zip(data.A, data.B, data.C)}
    extra = []
    for kind, (sfx, _) in HELD_STILL.items():
        if data.has_held_still(kind):
            extra += [row for row in zip(*_group(data, sfx)) if _key(row) not in seen]
    rows = extra + list(zip(data.A, data.B, data.C))
    A, B, C = (np.stack([r[k] for r in rows]) for k in range(3))
    return CalibrationData(A, B, C, name=data.name)


def _key(row):
    return np.round(np.concatenate([T[:3].ravel() for T in row]), 9).tobytes()


def plant(data, mistake) -> CalibrationData:
    """``data`` as a file with ``mistake`` (one of :data:`MISTAKES`) in it."""
    if mistake not in MISTAKES:
        raise ValueError(f"Expected `mistake` to be one of {', '.join(MISTAKES)}, got {mistake!r}")
    if mistake == "clean":
        return data
    if mistake.endswith("inverted"):
        m = mistake[0]
        return _streams(
            data, lambda *T: tuple(inverse_transform(t) if k == m else t for k, t in zip("ABC", T))
        )
    if mistake == "robots exchanged":
        swapped = _streams(data, lambda A, B, C: (C, B, A))
        # The A-fixed group is the C-fixed one once the robots are exchanged, and back.
        kw = {}
        for kind, new in (("A", "C"), ("C", "A")):
            if data.has_held_still(kind):
                kw.update(
                    zip(
                        [f"{m}_{HELD_STILL[new][0]}" for m in "ABC"],
                        _group(swapped, HELD_STILL[kind][0]),
                    )
                )
                kw[f"{HELD_STILL[new][0]}_group"] = getattr(data, f"{HELD_STILL[kind][0]}_group")
        return CalibrationData(swapped.A, swapped.B, swapped.C, name=data.name, **kw)
    if mistake.startswith("B x"):
        s = float(mistake[3:])
        return _streams(data, lambda A, B, C: (A, _scaled(B, s), C))
    if mistake.endswith("row late"):
        m = mistake[0]
        # Stream m's row i + 1 holds the measurement of the others' row i.
        streams = {k: getattr(data, k) for k in "ABC"}
        late = {k: (T[:-1] if k == m else T[1:]) for k, T in streams.items()}
        return replace(data, **late, metadata=dict(data.metadata))
    return untag(data)


def held_still_set(seed, n=120, m=30, noise=ABC) -> CalibrationData:
    """A simulated set with a hand-eye group whose held-still A is one reading on every row."""
    sim = simulate(n, m, noise, rng=seed)
    d = sim.data
    A_he = np.repeat(d.A_he[:1], m, axis=0)
    return replace(d, A_he=A_he, metadata=dict(d.metadata))


def _medians(data):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = calibrate(data).diagnostics["consistency"]
    return c["median_rotation_deg"], c["median_translation_mm"]


def trial(clean, mistake, tolerance=0.10, **options) -> dict:
    """Plant ``mistake`` in ``clean``, repair it, and compare the calibrations.

    Returns
    -------
    dict
        ``mistake``, ``verdict``, ``changes``, ``seconds`` (CPU time of the repair),
        ``ratio_rotation``, ``ratio_translation`` (the repaired set's median residuals over the
        clean set's; None when nothing was written), ``ok`` (both ratios within
        ``1 + tolerance``, and, for a clean set, nothing changed).
    """
    planted = plant(clean, mistake)
    t0 = time.process_time()
    repaired, changes, ranking, _ = repair_data(planted, **options)
    seconds = time.process_time() - t0
    out = {
        "mistake": mistake,
        "verdict": ranking.verdict,
        "changes": changes,
        "seconds": seconds,
        "ratio_rotation": None,
        "ratio_translation": None,
        "ok": False,
    }
    if repaired is None:
        return out
    ref, got = _medians(clean), _medians(repaired)
    out["ratio_rotation"], out["ratio_translation"] = got[0] / ref[0], got[1] / ref[1]
    out["ok"] = bool(max(got[0] / ref[0], got[1] / ref[1]) <= 1.0 + tolerance)
    if mistake == "clean":
        out["ok"] = out["ok"] and not changes
    return out


def rates(draws=20, n=120, mistakes=MISTAKES, nao=True, tolerance=0.10) -> list[dict]:
    """:func:`trial` for each mistake on ``draws`` simulated sets (and the NAO data).

    The simulated sets are :func:`simulated_set` draws (seed = draw), or :func:`held_still_set`
    ones for ``"held still untagged"``; NAO's held-still rows are looked for at
    :data:`NAO_REPEATABILITY`.

    Returns
    -------
    list of dict
        The trials, each with ``source`` (``"sim:<seed>"`` or ``"nao"``).
    """
    out = []
    sources = [(f"sim:{s}", s) for s in range(draws)] + ([("nao", None)] if nao else [])
    for mistake in mistakes:
        for name, seed in sources:
            if seed is None:
                clean, opts = load_nao(), {"repeatability": NAO_REPEATABILITY}
            elif mistake == "held still untagged":
                clean, opts = held_still_set(seed, n), {}
            else:
                clean, opts = simulated_set(seed, n)[0], {}
            out.append({"source": name, **trial(clean, mistake, tolerance, **opts)})
    return out
