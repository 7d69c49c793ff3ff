"""Candidate pools for experiment design: configurations (A, C) with the marker in view.

Three sources: a restricted workspace around a nominal pose (the simulation of the design
study), the built-in robot pairs of :mod:`studies.robots` sampled within their joint limits, and
robots given as URDF files. URDF kinematics come from ``pytransform3d.urdf.UrdfTransformManager``:
it is already a dependency (the cell picture draws with it), is maintained, parses URDF with
joint limits and computes link transforms from joint angles in pure Python, which is all a pool
needs; Pinocchio or roboticstoolbox-python would add a compiled or heavy dependency for the same
forward kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from relax.residuals import predict_B
from relax.se3 import exp_se3
from relax.units import deg_to_rad

from .robots import panda, puma560, ur5
from .scenarios import EXPERIMENT_TRUTH, VIEW, in_view

__all__ = ["Pool", "ROBOTS", "restricted_pool", "robot_pool", "urdf_robot", "UrdfRobot"]

#: Built-in robots by name.
ROBOTS = {"puma560": puma560, "panda": panda, "ur5": ur5}


@dataclass(frozen=True, eq=False)
class Pool:
    """Candidate configurations: A, C (n, 4, 4); joint angles ``qA``, ``qC`` (n, dof) if known."""

    A: np.ndarray
    C: np.ndarray
    qA: np.ndarray | None = None
    qC: np.ndarray | None = None
    truth: tuple = field(default=EXPERIMENT_TRUTH)

    def __len__(self):
        return len(self.A)

    def columns(self) -> dict:
        """Extra columns of a candidates file: the joint angles (rad), ``qA1..``, ``qC1..``."""
        out = {}
        for key, q in (("qA", self.qA), ("qC", self.qC)):
            if q is not None:
                out.update({f"{key}{k + 1}": q[:, k] for k in range(q.shape[1])})
        return out


def _nominal(rng, view=VIEW):
    """A Panda / UR5 configuration pair with the marker in the middle of the view."""
    nav, op = panda(), ur5()
    X, Y, Z = EXPERIMENT_TRUTH
    for _ in range(200):
        A = nav.fkine(nav.random_configurations(20000, rng))
        C = op.fkine(op.random_configurations(20000, rng))
        B = predict_B(A, C, X, Y, Z)
        narrow = dict(view, half_angle=view["half_angle"] / 3, facing=view["facing"] / 3)
        ok = np.flatnonzero(in_view(B, narrow))
        if ok.size:
            return A[ok[0]], C[ok[0]]
    raise RuntimeError("no nominal configuration with the marker in view")


def restricted_pool(n=600, rotation_deg=20.0, translation_m=0.15, rng=None, view=VIEW) -> Pool:
    """``n`` candidates within +-``rotation_deg`` (each axis) and +-``translation_m`` of a nominal
    pose of both flanges, marker in view (:func:`studies.scenarios.in_view`), truth
    :data:`studies.scenarios.EXPERIMENT_TRUTH`.
    """
    rng = np.random.default_rng(rng)
    A0, C0 = _nominal(rng, view or VIEW)
    X, Y, Z = EXPERIMENT_TRUTH
    got, have = [], 0
    for _ in range(1000):
        m = 4 * n
        A = A0 @ exp_se3(_offsets(m, deg_to_rad(rotation_deg), translation_m, rng))
        C = C0 @ exp_se3(_offsets(m, deg_to_rad(rotation_deg), translation_m, rng))
        ok = in_view(predict_B(A, C, X, Y, Z), view) if view else np.ones(m, bool)
        got.append((A[ok], C[ok]))
        have += int(ok.sum())
        if have >= n:
            break
    A, C = (np.concatenate(x)[:n] for x in zip(*got))
    return Pool(A, C)


def _offsets(m, angle, translation, rng):
    """Tangent offsets (m, 6), each rotation and translation coordinate uniform in
    +-``angle`` rad and +-``translation`` m."""
    return rng.uniform(-1, 1, (m, 6)) * np.repeat([angle, translation], 3)


def robot_pool(names, n=600, truth=EXPERIMENT_TRUTH, view=VIEW, rng=None, max_batches=200):
    """``n`` configurations of two robots (built-in names or :class:`UrdfRobot`) in view.

    Joint angles uniform within the joint limits; kept when the marker is inside the tracker's
    cone and range and faces it (``view``, as :data:`studies.scenarios.VIEW`).
    """
    rng = np.random.default_rng(rng)
    nav, op = (_robot(r) for r in names)
    X, Y, Z = truth
    got, have = [], 0
    for _ in range(max_batches):
        qA = nav.random_configurations(5000, rng)
        qC = op.random_configurations(5000, rng)
        A, C = nav.fkine(qA), op.fkine(qC)
        ok = in_view(predict_B(A, C, X, Y, Z), view)
        got.append((A[ok], C[ok], qA[ok], qC[ok]))
        have += int(ok.sum())
        if have >= n:
            break
    else:
        raise ValueError(
            f"Expected the robots {names} to show the marker to the tracker, got {have} of {n} "
            f"configurations in view after {max_batches * 5000} draws"
        )
    A, C, qA, qC = (np.concatenate(x)[:n] for x in zip(*got))
    return Pool(A, C, qA, qC, tuple(truth))


def _robot(spec):
    if not isinstance(spec, str):
        return spec
    if spec not in ROBOTS:
        raise ValueError(f"Expected a robot name in {sorted(ROBOTS)}, got {spec!r}")
    return ROBOTS[spec]()


@dataclass(frozen=True, eq=False)
class UrdfRobot:
    """A serial chain of a URDF file: forward kinematics from the base link to the last link."""

    name: str
    manager: object
    joints: tuple
    qlim: np.ndarray
    base: str
    tip: str

    @property
    def dof(self):
        return len(self.joints)

    def fkine(self, q) -> np.ndarray:
        q = np.atleast_2d(q)
        out = np.empty((len(q), 4, 4))
        for i, row in enumerate(q):
            for joint, angle in zip(self.joints, row):
                self.manager.set_joint(joint, angle)
            out[i] = self.manager.get_transform(self.tip, self.base)
        return out

    def random_configurations(self, n, rng=None, margin=0.0):
        rng = np.random.default_rng(rng)
        lo, hi = self.qlim[:, 0] + margin, self.qlim[:, 1] - margin
        return lo + (hi - lo) * rng.random((n, self.dof))


def urdf_robot(path, base=None, tip=None) -> UrdfRobot:
    """The serial chain of the URDF file ``path`` (movable joints with their limits).

    ``base`` and ``tip`` default to the root link and the link farthest from it.
    """
    from pytransform3d.urdf import UrdfTransformManager

    text = open(path).read()
    tm = UrdfTransformManager()
    try:
        tm.load_urdf(text)
    except Exception as exc:
        raise ValueError(f"Expected a URDF robot in {str(path)!r}, got: {exc}") from None
    joints = {
        name: (child, parent, lim)
        for name, (child, parent, _, _, lim, kind) in tm._joints.items()
        if kind in ("revolute", "prismatic", "continuous")
    }
    links = list(tm.nodes) if hasattr(tm, "nodes") else []
    parents = {child: parent for child, parent, _ in joints.values()}
    base = base or next(iter(tm._joints.values()))[1] if base is None else base
    tip = tip or max(links or parents, key=lambda link: _depth(link, parents))
    chain = [n for n, (child, _, _) in joints.items() if _is_ancestor(child, tip, parents)]
    if not chain:
        raise ValueError(f"Expected movable joints between {base!r} and {tip!r} in {path!r}")
    lim = np.array([_finite(joints[n][2]) for n in chain])
    return UrdfRobot(str(path), tm, tuple(chain), lim, base, tip)


def _finite(lim):
    lo, hi = lim
    lo = -np.pi if not np.isfinite(lo) else lo
    hi = np.pi if not np.isfinite(hi) else hi
    return lo, hi


def _depth(link, parents):
    d = 0
    while link in parents:
        link, d = parents[link], d + 1
    return d


def _is_ancestor(link, of, parents):
    while of is not None:
        if of == link:
            return True
        of = parents.get(of)
    return False
