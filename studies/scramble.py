r"""Lost correspondences: scrambling a data set's pairing, and simulated held-still groups.

:func:`scramble` permutes one measurement stream within each held-still group
(and within the joint measurements), so that a chosen fraction of the rows
no longer pairs the A, B and C that were recorded together, as happens when
the robot and tracker clocks are not synchronised. Correspondence-based
initializers suffer; the correspondence-free ones of :mod:`baselines.ma2018`
only see each stream's mean and covariance, which a permutation leaves as they were.

:func:`simulate_held_still` simulates Ma et al.'s set-up with the project's
Puma560 robots (:mod:`studies.robots`) and noise (:mod:`studies.simulate`):
groups with A, C or B held still, their rows concatenated as the joint
measurements (as in the NAO data and the source's comparison script).

References
----------
Q. Ma, Z. Goh, S. Ruan, G. S. Chirikjian, "Probabilistic approaches to the
AXB=YCZ calibration problem in multi-robot systems", Autonomous Robots 42,
2018. https://doi.org/10.1007/s10514-018-9744-8
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from relax.data import HELD_STILL, CalibrationData
from relax.residuals import predict_B
from relax.se3 import inverse_transform

from .robots import puma560
from .simulate import PAPER_TRUTH, TABLE2, Simulation, perturb

__all__ = ["scramble", "scramble_index", "simulate_held_still", "DEFAULT_STREAMS"]

#: Stream permuted per part by default: B (the tracker's), except where B is held still.
DEFAULT_STREAMS = {"joint": "B", "A": "B", "C": "B", "B": "C"}


def scramble_index(n, fraction, rng=None, groups=None):
    r"""A permutation of ``range(n)`` that moves ``round(fraction * size)`` rows of each group.

    The moved rows of a group are chosen at random and shifted cyclically
    among themselves in a random order (a single cycle), so exactly that many
    rows lose their partner: none is "scrambled" onto itself.

    Parameters
    ----------
    n : int
    fraction : float in [0, 1]
    rng : numpy.random.Generator or int or None
    groups : ndarray of int, shape (n,), optional
        Rows are only exchanged within a group; default one group.

    Returns
    -------
    ndarray of int, shape (n,)
    """
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"Expected `fraction` in [0, 1], got {fraction!r}")
    rng = np.random.default_rng(rng)
    groups = np.zeros(n, dtype=int) if groups is None else np.asarray(groups)
    if groups.shape != (n,):
        raise ValueError(f"Expected `groups` of shape ({n},), got {groups.shape}")
    perm = np.arange(n)
    for g in np.unique(groups):
        rows = np.flatnonzero(groups == g)
        k = int(round(fraction * rows.size))
        if k < 2:
            continue
        moved = rng.permutation(rows)[:k]
        perm[moved] = np.roll(moved, 1)
    return perm


def scramble(
    data: CalibrationData, fraction, rng=None, parts=("joint", "A", "C", "B"), streams=None
):
    """A copy of ``data`` with a fraction of its correspondences destroyed.

    Parameters
    ----------
    data : CalibrationData
    fraction : float in [0, 1]
        Fraction of the rows of each part (and of each still pose within it)
        whose stream is permuted (see :func:`scramble_index`).
    rng : numpy.random.Generator or int or None
    parts : sequence of str
        ``"joint"`` and the held-still kinds ``"A"`` (hand-eye), ``"C"``, ``"B"``
        to scramble; absent groups are skipped.
    streams : dict, optional
        Which measurement (``"A"``, ``"B"`` or ``"C"``) to permute per part;
        default :data:`DEFAULT_STREAMS` (B, and C in the B-fixed group, where
        permuting the constant B would change nothing).

    Returns
    -------
    CalibrationData
        ``metadata["scrambled"]`` records the fraction and parts; where a held-still group was
        scrambled, ``held_still_paired`` is False.
    """
    rng = np.random.default_rng(rng)
    streams = {**DEFAULT_STREAMS, **(streams or {})}
    changes = {}
    for part in parts:
        if part != "joint" and part not in HELD_STILL:
            raise ValueError(f"Expected `parts` among 'joint', 'A', 'B', 'C', got {part!r}")
        stream = streams[part]
        if stream not in ("A", "B", "C"):
            raise ValueError(f"Expected `streams[{part!r}]` to be 'A', 'B' or 'C', got {stream!r}")
        if part == "joint":
            changes[stream] = getattr(data, stream)[scramble_index(data.n, fraction, rng)]
            continue
        if not data.has_held_still(part):
            continue
        sfx = HELD_STILL[part][0]
        key = f"{stream}_{sfx}"
        T = getattr(data, key)
        changes[key] = T[scramble_index(len(T), fraction, rng, getattr(data, f"{sfx}_group"))]
        if fraction > 0:  # its rows no longer pair: not measurements of A X B = Y C Z
            changes["held_still_paired"] = False
    meta = {**data.metadata, "scrambled": {"fraction": float(fraction), "parts": list(parts)}}
    return replace(data, **changes, metadata=meta)


def simulate_held_still(
    m=50,
    groups=1,
    kinds=("A", "C", "B"),
    noise=TABLE2,
    rng=None,
    spread=0.35,
    truth=PAPER_TRUTH,
    robots=None,
) -> Simulation:
    r"""Simulated held-still groups (Ma et al.'s set-up) on two Puma560 robots.

    Each still pose holds one measurement constant: ``"A"`` the navigation
    robot at a random configuration while the operation robot moves, ``"C"``
    the reverse, ``"B"`` the tool at a constant pose in the tracker while both
    robots move (the operation robot's flange pose follows from the loop,
    :math:`C = Y^{-1} A X B Z^{-1}`, since no inverse kinematics is modelled).
    A moving robot visits configurations uniform within ``spread`` rad of a
    random centre configuration on each joint, so that each stream is
    concentrated enough for its SE(3) mean and covariance.

    Parameters
    ----------
    m : int
        Rows per still pose.
    groups : int
        Still poses per kind.
    kinds : sequence of {"A", "C", "B"}
    noise : Noise
        Right-perturbation noise on every measured transform (default Table 2),
        including the held-still one.
    rng : numpy.random.Generator or int or None
    spread : float
        Half-width [rad] of the joint ranges visited by a moving robot.
    truth : (X, Y, Z)
    robots : (DHRobot, DHRobot), optional
        Navigation and operation robots; default two Puma560.

    Returns
    -------
    Simulation
        ``data`` with the groups and, as joint measurements, all their rows
        concatenated (in the order of ``kinds``); ``B_true`` is the noise-free
        B of those joint rows.
    """
    rng = np.random.default_rng(rng)
    nav, op = robots if robots is not None else (puma560(), puma560())
    X, Y, Z = (np.asarray(T, dtype=float) for T in truth)

    def moving(robot):
        centre = robot.random_configurations(1, rng, margin=spread)
        return robot.fkine(centre + rng.uniform(-spread, spread, (m, robot.dof)))

    def still(robot):
        return np.repeat(robot.fkine(robot.random_configurations(1, rng)), m, axis=0)

    kw, joint = {}, []
    for kind in kinds:
        if kind not in ("A", "B", "C"):
            raise ValueError(f"Expected `kinds` among 'A', 'B', 'C', got {kind!r}")
        parts = []
        for _ in range(groups):
            if kind == "A":
                A, C = still(nav), moving(op)
                B = predict_B(A, C, X, Y, Z)
            elif kind == "C":
                A, C = moving(nav), still(op)
                B = predict_B(A, C, X, Y, Z)
            else:
                A = moving(nav)
                B = np.repeat(predict_B(A[:1], moving(op)[:1], X, Y, Z), m, axis=0)
                C = inverse_transform(Y) @ A @ X @ B @ inverse_transform(Z)
            parts.append((A, B, C))
        A, B, C = (np.concatenate([p[k] for p in parts]) for k in range(3))
        joint.append((A, B))
        noisy = [
            perturb(T, getattr(noise, s), noise.distribution, rng) for T, s in zip((A, B, C), "ABC")
        ]
        sfx = HELD_STILL[kind][0]
        kw.update({f"{s}_{sfx}": T for s, T in zip("ABC", noisy)})
        kw[f"{sfx}_group"] = np.repeat(np.arange(groups), m)
    rows = [[kw[f"{s}_{HELD_STILL[k][0]}"] for k in kinds] for s in "ABC"]
    data = CalibrationData(*(np.concatenate(r) for r in rows), name="held-still", **kw)
    return Simulation(data, (X, Y, Z), np.concatenate([b for _, b in joint]), noise)
