r"""The relaxations as cvxpy problems: the research interface and a test oracle.

:func:`formulate` returns a :class:`Formulation` whose ``problem`` is a DPP-compliant
:class:`cvxpy.Problem`: the data enter only through :class:`cvxpy.Parameter` objects, so
:meth:`Formulation.update` with a new data set re-solves without re-compiling (cvxpy caches the
canonicalisation of a DPP problem). The direct Clarabel/SCS paths of :mod:`relax.sdp.joint` and
:mod:`relax.sdp.conditional` stay the default for speed; these forms are for trying another lift,
another constraint or another solver, and the tests compare the two (same optimum, same bound).

``relaxation="joint"``
    The quaternion-tensor lift (:mod:`relax.sdp.lift`): 1000 moments ``m``,
    ``U = P m`` (64 x 64) PSD with trace one, cost ``8 n - q^T m`` with the parameter
    ``q = 8 n * (class sums of W)``. The joint lift has no redundant constraint to add: the unit
    norms of the three quaternions only enter through the trace (every partial trace of ``U`` is
    a moment sum), so ``"redundant"`` is the default set.
``relaxation="conditional"``
    The Shor relaxation in ``v = [h; vec R_X; vec R_Y]`` (19 x 19 PSD ``V``), cost
    ``6 n - 2 <K, V_xy>`` with the parameter ``K`` (9 x 9). ``"default"`` are the 41 independent
    constraints of :func:`relax.sdp.conditional.constraint_matrices`; ``"redundant"`` adds the
    handedness of the rows (18 more rows, :func:`conditional_redundant`).
``relaxation="se3"``
    The full-SE(3) surrogate (:mod:`relax.sdp.se3_lift`), 145 x 145 PSD.

Adding a constraint: ``constraints=["default", lambda f: [f.V[1, 1] + f.V[5, 5] <= 2]]``: a list
of names and callables, each called with the :class:`Formulation` (its ``V`` is the lifted
matrix) and returning cvxpy constraints.

Measured (2-core shared machine, cvxpy 1.9, n = 30): conditional through Clarabel about 10 ms a
re-solve; joint through SCS 0.1-0.3 s, through Clarabel 2-3 s.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..quaternion import matrix_from_quaternion
from ._formulation import Formulation
from .certificate import DEFAULT_TOL, summarize
from .lift import DIM as LIFT_DIM
from .lift import N_MOMENTS, cost_matrix, moment_classes

__all__ = ["formulate", "Formulation", "RELAXATIONS", "conditional_redundant"]

RELAXATIONS = ("joint", "conditional", "se3")


def formulate(data, relaxation="joint", constraints="default", noise=None, Z=None, estimate=None):
    """A relaxation of ``data`` as a DPP cvxpy problem.

    Parameters
    ----------
    data : CalibrationData
    relaxation : {"joint", "conditional", "se3"}
    constraints : {"default", "redundant", "learned"} or list
        A named set, or a list of names and callables ``f(formulation) -> list of constraints``.
    noise : NoiseModel or (float, float), optional
        ``"se3"`` only: the (rotation rad, translation m) scales of B that weight the surrogate,
        or with ``estimate`` the noise model whose residual covariances at it give each
        measurement's weights (:func:`relax.sdp.se3_relax.surrogate_weights`).
    estimate : Estimate, optional
        ``"se3"`` only: where the per-measurement weights are evaluated (and the length unit).
    Z : ndarray, shape (4, 4), optional
        ``"conditional"`` only: the R_Z it is conditioned on (``data.Z0`` style); required there.

    Returns
    -------
    Formulation
    """
    if relaxation not in RELAXATIONS:
        raise ValueError(f"Expected `relaxation` to be one of {RELAXATIONS}, got {relaxation!r}")
    if relaxation == "se3":
        from .se3_relax import SE3Formulation

        return SE3Formulation(data, constraints, noise, estimate)
    if relaxation == "joint":
        return JointFormulation(data, constraints)
    return ConditionalFormulation(data, constraints, Z)


def _split(constraints, names):
    items = [constraints] if isinstance(constraints, str) else list(constraints)
    named, extra = [], []
    for item in items:
        if callable(item):
            extra.append(item)
        elif item in names:
            named.append(item)
        else:
            raise ValueError(
                f"Expected `constraints` to hold names in {names} or callables, got {item!r}"
            )
    return named or ["default"], extra


class JointFormulation(Formulation):
    """The quaternion-tensor lift of the joint rotation problem (see the module docstring)."""

    relaxation = "joint"

    def __init__(self, data, constraints="default"):
        import cvxpy as cp

        named, extra = _split(constraints, ("default", "redundant"))
        mom = moment_classes().ravel()
        P = sp.csr_matrix((np.ones(mom.size), (np.arange(mom.size), mom)), (mom.size, 1000))
        self.m = cp.Variable(N_MOMENTS)
        self.q = cp.Parameter(N_MOMENTS)
        self.c0 = cp.Parameter(nonneg=True)
        self.parameters = {"q": self.q, "c0": self.c0}
        self.V = cp.reshape(P @ self.m, (LIFT_DIM, LIFT_DIM), order="C")
        cons = [self.V >> 0, cp.trace(self.V) == 1]
        self.constraint_names = ["psd", "trace"] + named
        cons += [c for f in extra for c in f(self)]
        self._build(self.c0 - self.q @ self.m, cons)
        self.update(data)

    def update(self, data):
        """Set the parameters from a new data set (no re-compilation)."""
        self.data, self.n = data, data.n
        self.W = cost_matrix(data.A, data.B, data.C)
        sums = np.bincount(moment_classes().ravel(), weights=self.W.ravel(), minlength=1000)
        self.q.value = 8.0 * self.n * sums
        self.c0.value = 8.0 * self.n
        return self

    def round(self):
        """Rotations (R_X, R_Y, R_Z) from the leading eigenvector of the solved U."""
        from .joint import maximize_product, round_product

        U = self.moment_matrix()
        factors, _ = maximize_product(self.W, round_product(np.linalg.eigh(U)[1][:, -1]))
        return tuple(matrix_from_quaternion(f) for f in factors)

    def certify(self, estimate, tol=DEFAULT_TOL):
        """Certificate of an estimate's rotations (:func:`relax.sdp.certify_rotations`)."""
        from .aposteriori import certify_rotations

        return certify_rotations(self.data, estimate, problem="joint", tol=tol)


def conditional_redundant():
    r"""Redundant rows of the conditional lift: handedness on the rows, ``r_i x r_j = h r_k``.

    The default set (:func:`relax.sdp.conditional.constraint_matrices`) has the handedness of
    the columns; on SO(3) the rows obey it too, which Wise et al. list among the redundant
    constraints. 9 rows per rotation, shape (18, 19, 19).
    """
    from .conditional import DIM, _sym

    mats = []
    for off in (1, 10):

        def at(i, j, off=off):  # entry (row i, column j) of the rotation, column-major vec
            return off + 3 * j + i

        for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
            for c in range(3):
                c1, c2 = (c + 1) % 3, (c + 2) % 3
                M = _sym(at(i, c1), at(j, c2)) - _sym(at(i, c2), at(j, c1)) - _sym(0, at(k, c))
                mats.append(M)
    return np.array(mats).reshape(-1, DIM, DIM)


class ConditionalFormulation(Formulation):
    """R_X, R_Y given R_Z: the Shor relaxation in ``v = [h; vec R_X; vec R_Y]``."""

    relaxation = "conditional"

    def __init__(self, data, constraints="default", Z=None):
        import cvxpy as cp

        from .conditional import DIM, constraint_matrices

        named, extra = _split(constraints, ("default", "redundant"))
        self.V = cp.Variable((DIM, DIM), symmetric=True)
        self.K = cp.Parameter((9, 9))
        self.c0 = cp.Parameter(nonneg=True)
        self.parameters = {"K": self.K, "c0": self.c0}
        mats = list(constraint_matrices())
        if "redundant" in named:
            mats += list(conditional_redundant())
        self.constraint_matrices = np.array(mats)
        cons = [self.V >> 0, self.V[0, 0] == 1]
        cons += [cp.sum(cp.multiply(M, self.V)) == 0 for M in mats[1:]]
        cons += [c for f in extra for c in f(self)]
        self.constraint_names = ["psd", "h^2 = 1"] + named
        objective = self.c0 - 2.0 * cp.sum(cp.multiply(self.K, self.V[1:10, 10:19]))
        self._build(objective, cons)
        self.Z = Z
        self.update(data, Z)

    def update(self, data, Z=None):
        """Set ``K`` from a data set and the R_Z to condition on (default: the previous one)."""
        from .conditional import conditional_cost_matrix

        if Z is None:
            Z = self.Z
        if Z is None:
            raise ValueError("Expected `Z` (4, 4) for the conditional relaxation, got None")
        self.data, self.n, self.Z = data, data.n, np.asarray(Z, float)
        self.Kmat = conditional_cost_matrix(data.A, data.B, data.C, self.Z[:3, :3])
        self.K.value = self.Kmat
        self.c0.value = 6.0 * self.n
        return self

    def round(self):
        """(R_X, R_Y) from the solved V (leading eigenvector, projection, Newton polish)."""
        from .conditional import _round, newton_xy

        RX, RY, _ = _round(self.moment_matrix())
        return newton_xy(self.Kmat, RX, RY)[:2]

    def certify(self, estimate, tol=DEFAULT_TOL):
        """Bound at the estimate's (R_X, R_Y) polished locally, for this formulation's R_Z."""
        from .certificate import conditional_certificate
        from .conditional import cost_matrix_19, newton_xy, stack

        RX, RY = newton_xy(self.Kmat, estimate.X[:3, :3], estimate.Y[:3, :3])[:2]
        cert = conditional_certificate(
            cost_matrix_19(self.Kmat, self.n), self.constraint_matrices, stack(RX, RY), self.n
        )
        out = summarize(cert["cost"], cert["lower_bound"], self.n, tol)
        out["rotations"] = (RX, RY)
        return out
