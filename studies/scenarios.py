r"""Scenarios of the studies: where the measurements of a trial come from.

Each scenario is a function ``(size, noise, rng) -> Draw``; :func:`draw` looks
them up by name (:data:`SCENARIOS`).

``paper31``
    The paper's section 3.1 (:func:`studies.simulate.simulate`): two Puma560,
    the printed X, Y, Z, a hand-eye group of 30, the Table 2 noise times
    ``noise``. A pool of 120 joint measurements is drawn, the first ``size``
    are the training set and all 120 are evaluated against the noise-free B,
    as in the paper's figure 2.
``paper31-gaussian``
    The same with Gaussian noise whose standard deviations are the Table 2
    levels (the model under which the Cramér–Rao bound is computed).
``wu2016``
    The simulation of Wu et al. (2016), section VI: Puma560 poses whose
    rotations are drawn around two standard configurations with their
    translations held, the X, Y, Z of that paper, and its three noise levels
    ``"small"``, ``"medium"``, ``"big"`` (:data:`WU2016_NOISE`); a hand-eye group
    (A at the standard pose) is added for the methods that need one. Evaluated on
    100 further measurements.
``experiment32``
    Modelled on the paper's section 3.2: a Franka Panda (7-DOF) carrying the
    tracker, a UR5 as the 6-DOF operation robot, the calibrated X, Y, Z printed
    in 3.2 as truth (:data:`EXPERIMENT_TRUTH`), tracker noise typical of an NDI
    Polaris times ``noise`` (:data:`POLARIS_NOISE`), and only poses in which
    the tracker sees the tool (:func:`in_view`). A pool of 100 joint
    measurements as in the paper, the first ``size`` for training.
``nao``
    The NAO data of Ma et al. (2018), split at random into ``size`` training
    triples (half when ``size`` is 0) and the held-out rest.

References
----------
Y. Qin et al., Sensors 22(5):1861, 2022. https://doi.org/10.3390/s22051861

L. Wu, J. Wang, L. Qi, K. Wu, H. Ren, M. Q.-H. Meng, "Simultaneous hand-eye,
tool-flange, and robot-robot calibration for comanipulation by solving the
AXB = YCZ problem", IEEE T-RO 32(2):413-428, 2016.
https://doi.org/10.1109/TRO.2016.2530079 (settings as in the authors'
published simulation script, https://github.com/drliaowu/AXBYCZ, ``main.m``).

Q. Ma, Z. Goh, S. Ruan, G. S. Chirikjian, Autonomous Robots 42, 2018.
https://doi.org/10.1007/s10514-018-9744-8
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
from dataclasses import dataclass

import numpy as np

from relax.data import CalibrationData
from relax.noise import NoiseModel
from relax.residuals import predict_B
from relax.se3 import make_transform
from relax.so3 import exp_so3, project_so3
from relax.units import deg_to_rad, mm_to_m

from .robots import panda, puma560, ur5
from .simulate import TABLE2, Noise, noise_model, perturb, simulate

__all__ = [
    "Draw",
    "SCENARIOS",
    "draw",
    "restore_signs",
    "EXPERIMENT_TRUTH",
    "POLARIS_NOISE",
    "WU2016_NOISE",
    "WU2016_TRUTH",
    "in_view",
    "wu2016_noise_model",
]


@dataclass(frozen=True, eq=False)
class Draw:
    """The measurements of one trial.

    Attributes
    ----------
    data : CalibrationData
        What a method is given (training set, with its hand-eye group).
    test : CalibrationData
        Where its predictions of B are evaluated.
    B_true : ndarray, shape (k, 4, 4) or None
        Noise-free B of ``test`` (simulations), else None: errors are then
        against the measured, held-out B.
    truth : (X, Y, Z) or None
    noise : NoiseModel or None
        The Gaussian model of the simulated noise, when there is one (for the
        Cramér–Rao bound).
    pooled : bool
        Whether ``test`` is the pool whose first ``data.n`` measurements are the training set.
    """

    data: CalibrationData
    test: CalibrationData
    B_true: np.ndarray | None = None
    truth: tuple | None = None
    noise: NoiseModel | None = None
    pooled: bool = False


def _scale(noise):
    try:
        s = float(noise)
    except (TypeError, ValueError):
        raise ValueError(
            f"Expected `noise` to be a number (a multiple of the scenario's noise), got {noise!r}"
        ) from None
    if not np.isfinite(s) or s < 0:
        raise ValueError(f"Expected `noise` to be a finite number >= 0, got {noise!r}")
    return s


def _pool(sim, size, name):
    k = max(int(size), 0) or sim.data.n
    return dataclasses.replace(sim.data.subset(np.arange(k)), name=name)


# --- the paper's section 3.1 ----------------------------------------------------------------


def paper31(size, noise, rng, distribution="uniform"):
    level = _scale(noise)
    nz = TABLE2.scaled(level)
    nz = Noise(nz.A, nz.B, nz.C, distribution)
    sim = simulate(n=max(120, int(size)), m=30, noise=nz, rng=rng)
    return Draw(
        _pool(sim, size, "paper31"),
        sim.data,
        sim.B_true,
        sim.truth,
        noise_model(nz) if level else None,
        True,
    )


def paper31_gaussian(size, noise, rng):
    return paper31(size, noise, rng, distribution="gaussian")


# --- Wu et al. 2016 -------------------------------------------------------------------------


def _rz(theta):
    return exp_so3(np.array([0.0, 0.0, theta]))


#: X, Y, Z of Wu et al.'s simulation (rotations about z, translations in metres).
WU2016_TRUTH = (
    make_transform(_rz(np.pi / 2 + 0.01), [0.0, 0.0, 0.197]),
    make_transform(_rz(np.pi - 0.02), [2.010, 0.0, 0.0]),
    make_transform(_rz(np.pi / 4 + 0.01), [0.0, 0.0, 0.102]),
)

#: Wu et al.'s three noise levels: maxima of the rotation angle [rad] and translation length [m]
#: of each perturbation, for A, B, C.
WU2016_NOISE = {
    "small": {
        "A": (deg_to_rad(0.025), mm_to_m(0.1)),
        "B": (deg_to_rad(0.05), mm_to_m(0.2)),
        "C": (deg_to_rad(0.025), mm_to_m(0.1)),
    },
    "medium": {
        "A": (deg_to_rad(0.1), mm_to_m(0.5)),
        "B": (deg_to_rad(0.2), mm_to_m(1.0)),
        "C": (deg_to_rad(0.1), mm_to_m(0.5)),
    },
    "big": {
        "A": (deg_to_rad(0.25), mm_to_m(1.0)),
        "B": (deg_to_rad(0.5), mm_to_m(2.0)),
        "C": (deg_to_rad(0.25), mm_to_m(1.0)),
    },
}

_WU_QA = np.array([0.0, np.pi / 3, -5 * np.pi / 6, 0.0, -np.pi / 4, 0.0])
_WU_QC = np.array([0.0, -np.pi / 3, -np.pi / 6, 0.0, np.pi / 4, 0.0])


def _wu_poses(T_std, n, rng):
    """Wu et al.'s poses: R_std Rx(u) Ry(v) Rz(w), u, v ~ U(-pi/4, pi/4), w ~ U(-pi, pi).

    The translation is held.
    """
    u = rng.uniform(-np.pi / 4, np.pi / 4, (n, 2))
    w = rng.uniform(-np.pi, np.pi, n)
    z = np.zeros(n)
    R = (
        T_std[:3, :3]
        @ exp_so3(np.stack([u[:, 0], z, z], -1))
        @ exp_so3(np.stack([z, u[:, 1], z], -1))
        @ exp_so3(np.stack([z, z, w], -1))
    )
    return make_transform(R, np.broadcast_to(T_std[:3, 3], (n, 3)))


def _wu_noise(T, level, rng):
    """Wu et al.'s noise: rotation about a random axis by U(0, a) on the right.

    The translation moves by U(0, b) in a random direction.
    """
    n = T.shape[0]
    axis = rng.uniform(-1, 1, (n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    ang = level[0] * rng.random(n)
    d = rng.uniform(-1, 1, (n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    out = T.copy()
    out[:, :3, :3] = T[:, :3, :3] @ exp_so3(axis * ang[:, None])
    out[:, :3, 3] = T[:, :3, 3] + d * (level[1] * rng.random(n))[:, None]
    return out


def wu2016(size, noise, rng, m=30, n_test=100):
    if noise not in WU2016_NOISE:
        raise ValueError(
            "Expected `noise` for scenario 'wu2016' to be one of "
            f"{sorted(WU2016_NOISE)}, got {noise!r}"
        )
    lv = WU2016_NOISE[noise]
    robot = puma560()
    A_std, C_std = robot.fkine(_WU_QA), robot.fkine(_WU_QC)
    X, Y, Z = WU2016_TRUTH
    n = int(size)
    A = _wu_poses(A_std, n + n_test, rng)
    C = _wu_poses(C_std, n + n_test, rng)
    B = predict_B(A, C, X, Y, Z)
    A_he = np.repeat(A_std[None], m, axis=0)
    C_he = _wu_poses(C_std, m, rng)
    B_he = predict_B(A_he, C_he, X, Y, Z)
    An, Bn, Cn = (_wu_noise(T, lv[k], rng) for T, k in ((A, "A"), (B, "B"), (C, "C")))
    he = [_wu_noise(T, lv[k], rng) for T, k in ((A_he, "A"), (B_he, "B"), (C_he, "C"))]
    data = CalibrationData(
        An[:n], Bn[:n], Cn[:n], A_he=he[0], B_he=he[1], C_he=he[2], name="wu2016"
    )
    test = CalibrationData(An[n:], Bn[n:], Cn[n:], name="wu2016-test")
    return Draw(data, test, B[n:], WU2016_TRUTH, wu2016_noise_model(noise))


def wu2016_noise_model(level) -> NoiseModel:
    r"""The covariance of Wu et al.'s noise as a :class:`relax.noise.NoiseModel`.

    An angle :math:`\theta \sim U(0, a)` about a direction :math:`u` drawn
    symmetrically in the three axes has zero mean and per-axis variance
    :math:`E[\theta^2]E[u_k^2] = (a^2/3)(1/3)`, so standard deviation
    :math:`a/3`; the translation likewise. The noise is not Gaussian, so the
    Cramér–Rao bound computed with this model is that of Gaussian noise of the
    same covariance, not a bound for this noise.
    """
    lv = WU2016_NOISE[level]

    def third(p):
        return p[0] / 3, p[1] / 3

    return NoiseModel(B=third(lv["B"]), A=third(lv["A"]), C=third(lv["C"]))


# --- the paper's section 3.2, modelled ------------------------------------------------------

# The calibrated X, Y, Z printed at the end of section 3.2, as extracted (signs lost): the rotation
# entries row-major and the translations [m].
_PRINTED_32 = {
    "X": (
        [0.0224, 0.6975, 0.7162, 0.0053, 0.7165, 0.6976, 0.9997, 0.0118, 0.0197],
        [0.0444, 0.0838, 0.0391],
    ),
    "Y": (
        [0.9999, 0.0043, 0.0131, 0.0042, 1.0000, 0.0070, 0.0132, 0.0069, 0.9999],
        [2.0005, 0.3546, 0.0361],
    ),
    "Z": (
        [0.7798, 0.3858, 0.4931, 0.6261, 0.4729, 0.6200, 0.0060, 0.7921, 0.6103],
        [0.0603, 0.0134, 0.0409],
    ),
}


def restore_signs(magnitudes, tol=2e-3):
    r"""A proper rotation with the given entry magnitudes (the text extraction lost the signs).

    Every sign pattern :math:`S \in \{\pm 1\}^{3\times3}` is tried; those for
    which :math:`R = S \circ |R|` has :math:`\det R > 0` and
    :math:`\max|R^\top R - I| \le` ``tol`` (the printed 4 decimals) are
    rotations. Orthonormality fixes the signs only up to flipping rows and
    columns in pairs (16 patterns, 32 when entries are tiny), so the choice is
    made by a stated rule: fewest minus signs, then the largest trace (the
    smallest rotation angle), then the first pattern in row-major order with
    ``+`` before ``-``. The result is projected onto SO(3).

    Parameters
    ----------
    magnitudes : array_like, shape (9,) or (3, 3)
    tol : float

    Returns
    -------
    ndarray, shape (3, 3)
    """
    a = np.abs(np.asarray(magnitudes, dtype=float).reshape(3, 3))
    best = None
    for s in itertools.product((1, -1), repeat=9):
        S = np.array(s, dtype=float).reshape(3, 3)
        R = a * S
        if np.linalg.det(R) <= 0 or np.abs(R.T @ R - np.eye(3)).max() > tol:
            continue
        key = (int((S < 0).sum()), -float(np.trace(R)), tuple(-S.ravel()))
        if best is None or key < best[0]:
            best = (key, R)
    if best is None:
        raise ValueError(
            f"Expected magnitudes of a rotation matrix (to within {tol}), got {a.tolist()}"
        )
    return project_so3(best[1])


#: X, Y, Z of the paper's section 3.2, signs restored by :func:`restore_signs`, translations as
#: printed.
EXPERIMENT_TRUTH = tuple(make_transform(restore_signs(r), t) for r, t in _PRINTED_32.values())

#: Tracker noise typical of an NDI Polaris (Vega: 0.12 mm RMS volumetric accuracy) for a marker
#: array, and robot kinematic noise; Gaussian standard deviations per axis (rotation rad,
#: translation m).
POLARIS_NOISE = Noise(
    A=(deg_to_rad(0.02), mm_to_m(0.05)),
    B=(deg_to_rad(0.1), mm_to_m(0.1)),
    C=(deg_to_rad(0.02), mm_to_m(0.05)),
    distribution="gaussian",
)

#: The modelled measurement volume: depth along the tracker's -z axis [m], half-angle of the cone,
#: and the largest angle between the tool's z axis and the line of sight back to the tracker.
VIEW = {"near": 0.95, "far": 2.4, "half_angle": deg_to_rad(25), "facing": deg_to_rad(60)}


def in_view(B, view=VIEW):
    """Which tracker measurements B (n, 4, 4) see the tool: in the volume, facing the tracker.

    The tracker looks along its -z axis (tool positions have negative z, as a
    Polaris reports them); the tool's markers face along its +z axis.
    """
    p = B[:, :3, 3]
    depth = -p[:, 2]
    lateral = np.linalg.norm(p[:, :2], axis=1)
    dist = np.linalg.norm(p, axis=1)
    facing = np.einsum("ni,ni->n", B[:, :3, 2], -p) / np.maximum(dist, 1e-12)
    return (
        (depth > view["near"])
        & (depth < view["far"])
        & (lateral < np.tan(view["half_angle"]) * depth)
        & (facing > np.cos(view["facing"]))
    )


def _visible(nav, op, n, rng, A_fixed=None, batch=20000, max_batches=200):
    """``n`` noise-free (A, C, B) with the tool in view.

    Drawn by rejection sampling over joint configurations.
    """
    X, Y, Z = EXPERIMENT_TRUTH
    got = []
    have = 0
    for _ in range(max_batches):
        A = (
            np.repeat(A_fixed[None], batch, axis=0)
            if A_fixed is not None
            else nav.fkine(nav.random_configurations(batch, rng))
        )
        C = op.fkine(op.random_configurations(batch, rng))
        B = predict_B(A, C, X, Y, Z)
        ok = in_view(B)
        got.append((A[ok], C[ok], B[ok]))
        have += int(ok.sum())
        if have >= n:
            break
    else:
        raise RuntimeError(
            f"Only {have} of {n} poses with the tool in view after {max_batches} batches"
        )
    A, C, B = (np.concatenate(x)[:n] for x in zip(*got))
    return A, C, B


def experiment32(size, noise, rng, m=30, pool=100):
    level = _scale(noise)
    nz = POLARIS_NOISE.scaled(level)
    nav, op = panda(), ur5()
    n = max(pool, int(size))
    A, C, B = _visible(nav, op, n, rng)
    A0 = A[0]  # a navigation pose known to see the operation workspace, held for the Z0 group
    A_he, C_he, B_he = _visible(nav, op, m, rng, A_fixed=A0)

    def noisy(T, p):
        return perturb(T, p, nz.distribution, rng)

    An, Bn, Cn = noisy(A, nz.A), noisy(B, nz.B), noisy(C, nz.C)
    he = (noisy(A_he, nz.A), noisy(B_he, nz.B), noisy(C_he, nz.C))
    k = int(size) or n
    data = CalibrationData(
        An[:k], Bn[:k], Cn[:k], A_he=he[0], B_he=he[1], C_he=he[2], name="experiment32"
    )
    test = CalibrationData(An, Bn, Cn, name="experiment32-pool")
    return Draw(data, test, B, EXPERIMENT_TRUTH, noise_model(nz) if level else None, True)


# --- NAO real data --------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _nao():
    from relax.io import load_nao

    return load_nao()


def nao(size, noise, rng):
    data = _nao()
    k = int(size) if size else data.n // 2
    if not 3 <= k < data.n:
        raise ValueError(
            f"Expected `size` for scenario 'nao' in [3, {data.n - 1}] (or 0 for half), got {size!r}"
        )
    train, test = data.split(k / data.n, rng=rng)
    return Draw(train, test)


SCENARIOS = {
    "paper31": paper31,
    "paper31-gaussian": paper31_gaussian,
    "wu2016": wu2016,
    "experiment32": experiment32,
    "nao": nao,
}


def draw(name, size, noise, rng) -> Draw:
    """The measurements of one trial of scenario ``name``."""
    if name not in SCENARIOS:
        raise ValueError(f"Expected `scenario` to be one of {sorted(SCENARIOS)}, got {name!r}")
    return SCENARIOS[name](size, noise, np.random.default_rng(rng))
