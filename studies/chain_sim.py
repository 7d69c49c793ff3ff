r"""Simulated data sets of any closed chain, and their Cramér–Rao bound.

A draw of chain ``"A X B = Y"`` (or any other, :class:`relax.chain.Chain`): random unknowns,
random known streams (:func:`studies.simulate.random_transforms`, LibC3P's generator, with
:data:`DESIGN_SIGMA`), the measured stream solved from the others so that the chain closes, then
Gaussian right-perturbations on every stream (:func:`studies.simulate.perturb`): a *sensor* stream
(a camera or tracker) gets :data:`SENSOR` per axis, a *robot* stream :data:`ROBOT`, both times the
noise level. Which stream is which is :data:`ROLES` (OpenCV's orientation for ``"A X = Y B"``:
A = world2cam, B = base2gripper).

The bound is the inverse Fisher information at the truth under the simulated noise,

.. math::

    F = \sum_i J_i^\top \Sigma_i^{-1} J_i, \qquad
    \Sigma_i = \sum_T G_{T,i}\,\Sigma_T\,G_{T,i}^\top,

with :math:`J_i` the chain kernel's Jacobian (:class:`relax.chain.ChainKernel`) and
:math:`\Sigma_i` the residual covariance of every stream's noise
(:func:`relax.chain.problem.stream_covariances`), both on the noise-free streams.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relax.chain import Chain, ChainKernel
from relax.chain.information import measurement_information
from relax.se3 import inverse_transform
from relax.so3 import rotation_angle
from relax.units import deg_to_rad, mm_to_m

from .simulate import perturb, random_transforms

__all__ = [
    "SENSOR",
    "ROBOT",
    "ROLES",
    "DESIGN_SIGMA",
    "ChainDraw",
    "draw_chain",
    "chain_bound",
    "stream_scales",
    "squared_errors",
    "bound_traces",
]

#: Per-axis standard deviations (rotation [rad], translation [m]) of a camera or tracker pose.
SENSOR = (deg_to_rad(0.1), mm_to_m(0.5))
#: Per-axis standard deviations of a robot's forward kinematics.
ROBOT = (deg_to_rad(0.02), mm_to_m(0.1))
#: The sensor streams of each chain; the others are robots.
ROLES = {
    "A X B = Y": ("B",),  # A gripper2base, B target2cam (OpenCV's eye-in-hand)
    "A X = Y B": ("A",),  # A world2cam, B base2gripper (calibrateRobotWorldHandEye)
    "A X = X B": ("B",),  # A the gripper's motion, B the camera's
    "A X B Y = Z C W D": ("B", "D"),  # A, C robots; B, D sensors (LibC3P's AXBY = ZCWD)
    "A X B = Y C Z": ("B",),  # A, C robots; B the tracker
}
#: Rotation-vector [rad] and translation [m] standard deviations of the random design.
DESIGN_SIGMA = (0.8, 0.3)


@dataclass(frozen=True, eq=False)
class ChainDraw:
    """One simulated data set: ``streams`` (noisy), ``clean`` (noise-free), ``truth`` (name ->
    (4, 4)), ``scales`` (stream -> (rad, m)) and the parsed ``chain``."""

    chain: Chain
    truth: dict
    clean: dict
    streams: dict
    scales: dict

    @property
    def truth_stack(self) -> np.ndarray:
        """The unknowns (k, 4, 4) in the chain's order."""
        return np.stack([self.truth[u] for u in self.chain.unknowns])


def stream_scales(chain, level=1.0) -> dict:
    """Per-stream noise (rad, m) of ``chain`` at ``level`` times :data:`SENSOR` / :data:`ROBOT`."""
    chain = Chain.parse(chain)
    sensors = ROLES.get(chain.equation, (chain.measured,))
    return {s: tuple(level * v for v in (SENSOR if s in sensors else ROBOT)) for s in chain.streams}


def draw_chain(equation, n, level, rng, sigma=DESIGN_SIGMA) -> ChainDraw:
    """A noisy data set of ``equation`` with ``n`` measurements at noise ``level``.

    Parameters
    ----------
    equation : str
    n : int
    level : float
        Times :data:`SENSOR` and :data:`ROBOT`; 0 gives noise-free data.
    rng : numpy.random.Generator
    sigma : (float, float)
        The design's rotation-vector [rad] and translation [m] standard deviations.
    """
    if int(n) < 1:
        raise ValueError(f"Expected `n` >= 1, got {n!r}")
    chain = Chain.parse(equation)
    truth = dict(zip(chain.unknowns, random_transforms(len(chain.unknowns), rng, sigma)))
    clean = {s: random_transforms(int(n), rng, sigma) for s in chain.streams}
    clean[chain.measured] = np.broadcast_to(np.eye(4), (int(n), 4, 4)).copy()
    Ts = np.stack([truth[u] for u in chain.unknowns])
    clean[chain.measured] = ChainKernel(chain, clean).predict(Ts)
    scales = stream_scales(chain, level)
    noisy = {s: perturb(T, scales[s] if level else None, "gaussian", rng) for s, T in clean.items()}
    return ChainDraw(chain, truth, clean, noisy, scales)


def chain_bound(chain, truth, clean, scales) -> np.ndarray:
    """The Cramér–Rao bound (6k, 6k) of the unknowns' right perturbations (module docstring).

    Parameters
    ----------
    chain : str or Chain
    truth : ndarray, shape (k, 4, 4)
        In the chain's order.
    clean : mapping of str to ndarray, shape (n, 4, 4)
        The noise-free streams.
    scales : mapping of str to (float, float)
        Every noisy stream's (rad, m).
    """
    chain = Chain.parse(chain)
    return np.linalg.inv(measurement_information(chain, clean, truth, scales).sum(axis=0))


def squared_errors(estimate, truth, names) -> dict:
    """Per unknown in ``names``: (squared geodesic angle [rad^2], squared translation error
    [m^2]) of ``estimate[name]`` (4, 4) against ``truth[name]``; missing ones are NaN."""
    out = {}
    for u in names:
        E = estimate.get(u) if estimate is not None else None
        if E is None:
            out[u] = (np.nan, np.nan)
            continue
        T = truth[u]
        D = inverse_transform(T) @ np.asarray(E, float)
        out[u] = (
            float(rotation_angle(D[:3, :3]) ** 2),
            float(np.sum((np.asarray(E, float)[:3, 3] - T[:3, 3]) ** 2)),
        )
    return out


def bound_traces(crb, names) -> dict:
    """Per unknown: the traces of the bound's rotation and translation 3x3 blocks (rad^2, m^2),
    the expected squared errors of an efficient estimator."""
    d = np.diag(np.asarray(crb)).reshape(-1, 2, 3).sum(axis=-1)
    return {u: (float(d[k, 0]), float(d[k, 1])) for k, u in enumerate(names)}
