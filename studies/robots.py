"""Serial robots from Denavit–Hartenberg parameters: forward kinematics, vectorised."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relax.units import deg_to_rad

__all__ = ["DHRobot", "puma560"]


@dataclass(frozen=True)
class DHRobot:
    """A serial arm in standard DH convention, ``T_k = Rz(theta) Tz(d) Tx(a) Rx(alpha)``.

    Lengths in metres, angles in radians; ``qlim`` is (dof, 2).
    """

    name: str
    a: np.ndarray
    d: np.ndarray
    alpha: np.ndarray
    qlim: np.ndarray
    offset: np.ndarray | None = None
    modified: bool = False  # modified (Craig) DH: T_k = Rx(alpha_{k-1}) Tx(a_{k-1}) Rz(theta) Tz(d)

    @property
    def dof(self) -> int:
        return len(self.a)

    def fkine(self, q) -> np.ndarray:
        """Flange poses in the base frame, ``q`` (..., dof) -> (..., 4, 4)."""
        q = np.asarray(q, dtype=float)
        theta = q + (0.0 if self.offset is None else self.offset)
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = np.cos(self.alpha), np.sin(self.alpha)
        z, o = np.zeros_like(ct), np.ones_like(ct)
        a, d = np.broadcast_to(self.a, ct.shape), np.broadcast_to(self.d, ct.shape)
        ca, sa = np.broadcast_to(ca, ct.shape), np.broadcast_to(sa, ct.shape)
        if not self.modified:
            rows = [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [z, sa, ca, d],
                [z, z, z, o],
            ]
        else:
            rows = [
                [ct, -st, z, a],
                [st * ca, ct * ca, -sa, -d * sa],
                [st * sa, ct * sa, ca, d * ca],
                [z, z, z, o],
            ]
        L = np.stack([np.stack(r, -1) for r in rows], -2)  # (..., dof, 4, 4)
        T = L[..., 0, :, :]
        for k in range(1, self.dof):
            T = T @ L[..., k, :, :]
        return T

    def random_configurations(self, n, rng=None, margin=0.0) -> np.ndarray:
        """``n`` configurations (n, dof), uniform in the joint limits shrunk by ``margin`` rad."""
        rng = np.random.default_rng(rng)
        lo, hi = self.qlim[:, 0] + margin, self.qlim[:, 1] - margin
        return lo + (hi - lo) * rng.random((n, self.dof))


def puma560() -> DHRobot:
    """The Puma 560 in standard DH parameters, as in Corke's Robotics Toolbox (``mdl_puma560``).

    References
    ----------
    P. I. Corke, B. Armstrong-Helouvry, "A search for consensus among model
    parameters reported for the PUMA 560 robot", ICRA 1994.
    https://doi.org/10.1109/ROBOT.1994.351360
    """
    return DHRobot(
        name="Puma560",
        a=np.array([0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0]),
        d=np.array([0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0]),
        alpha=np.array([np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0.0]),
        qlim=deg_to_rad(
            np.array([[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266]])
        ),
    )


# --- Appended for the studies: the Panda (navigation robot of the paper's section 3.2), a UR5 ---


@dataclass(frozen=True)
class FlangedDHRobot(DHRobot):
    """A DH arm with a fixed transform ``flange`` (4, 4) after its last joint.

    For example the Panda's flange offset.
    """

    flange: np.ndarray | None = None

    def fkine(self, q) -> np.ndarray:
        T = DHRobot.fkine(self, q)
        return T if self.flange is None else T @ self.flange


def panda() -> FlangedDHRobot:
    """Franka Emika Panda, 7-DOF, in Franka's modified (Craig) DH parameters.

    Row k holds ``(a_{k-1}, d_k, alpha_{k-1})`` as in Franka's documentation, with the joint
    limits published there; the flange is 0.107 m past joint 7.

    References
    ----------
    Franka Emika, "Robot and interface specifications: Denavit–Hartenberg
    parameters" (Franka Control Interface documentation),
    https://frankaemika.github.io/docs/control_parameters.html
    """
    flange = np.eye(4)
    flange[2, 3] = 0.107
    return FlangedDHRobot(
        name="Panda",
        a=np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]),
        d=np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]),
        alpha=np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2]),
        qlim=np.array(
            [
                [-2.8973, 2.8973],
                [-1.7628, 1.7628],
                [-2.8973, 2.8973],
                [-3.0718, -0.0698],
                [-2.8973, 2.8973],
                [-0.0175, 3.7525],
                [-2.8973, 2.8973],
            ]
        ),
        modified=True,
        flange=flange,
    )


def ur5() -> DHRobot:
    """Universal Robots UR5, 6-DOF, standard DH parameters.

    Joint limits +-2 pi, as the controller allows.

    References
    ----------
    Universal Robots, "DH parameters for calculations of kinematics and
    dynamics", https://www.universal-robots.com/articles/ur/application-installation/dh-parameters-for-calculations-of-kinematics-and-dynamics/
    """
    return DHRobot(
        name="UR5",
        a=np.array([0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]),
        d=np.array([0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]),
        alpha=np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]),
        qlim=np.tile([-2 * np.pi, 2 * np.pi], (6, 1)),
    )
