r"""The rotations alone of every hypothesis: one shared moment matrix per row pairing.

A hypothesis (:mod:`relax.diagnostics.hypotheses`) changes the rotations of a file in two ways
only: a stream inverted (its quaternion conjugated) and one stream re-paired (a lag). B's
translation scale does not touch them, and a hypothesis and its partner fit them exactly as well.
So the rotation part of every hypothesis is the quaternion-tensor lift's cost
(:mod:`relax.sdp.lift`)

.. math::

    f = \frac1n \sum_i \|R_{A_i} R_X R_{B_i} - R_Y R_{C_i} R_Z\|_F^2 = 8\,(1 - u^\top W u),
    \qquad W = T\, D\, M\, D\, T^\top ,

where :math:`u = q_X \otimes q_Y \otimes q_Z`, :math:`M = \frac1n \sum_i z_i z_i^\top` is the
moment matrix of the file's own quaternion products :math:`z_i = q_{A_i} \otimes q_{B_i} \otimes
q_{C_i}` (64 x 64), :math:`T` the fixed trilinear map from :math:`z_i` to the lift's
measurement vector, and :math:`D = D_A \otimes D_B \otimes D_C` with :math:`D_m = \mathrm{diag}(1,
-1, -1, -1)` for an inverted stream, else the identity. One pass over the rows per pairing
(the file's own and each lag) serves all eight inversions; each hypothesis then costs a 64 x 64
problem whatever n is: the lift's leading eigenvector rounded and improved by alternating 4 x 4
eigenproblems (:func:`relax.sdp.joint.maximize_product`), or, from a nearby start (the same
inversions without the lag, on data whose consecutive rows are alike), the alternating steps
alone.

:class:`RotationScreen` is what :func:`relax.diagnostics.conventions.rank_hypotheses` runs first:
the full closed form (translations, B's scale, the noise-model score) is then computed only for
the hypotheses whose rotations fit nearly as well as the best's.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cache

import numpy as np

from ..estimate import Estimate
from ..quaternion import matrix_from_quaternion, quaternion_from_matrix
from ..sdp.joint import maximize_products, round_products
from ..sdp.lift import DIM, project_L, quaternion_vectors
from ..sdp.solver import single_thread
from ..translation import solve_translations
from .consistency import inverted
from .hypotheses import _lagged

__all__ = ["RotationFit", "RotationScreen", "SWEEPS", "WARM_SWEEPS"]

#: Cap on the alternating sweeps per hypothesis (the lift's where many hypotheses are made,
#: :data:`relax.sdp.rounding.HYPOTHESIS_SWEEPS`).
SWEEPS = 20
#: The cap from a nearby start: enough to rank the lag that fits first (NAO's A paired one row
#: late: 0.0060 after 5 sweeps, 0.0053 after 20, from 0.0129 unlagged), while a wrong lag, whose
#: start is no nearer than any other point, is not worth converging.
WARM_SWEEPS = 5
_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


@cache
def _trilinear():
    """``T`` (64, 64): the lift's measurement vector is ``T @ (qA (x) qB (x) qC)``."""
    E = np.eye(4)
    a, b, c = (g.ravel() for g in np.meshgrid(range(4), range(4), range(4), indexing="ij"))
    T = quaternion_vectors(E[a], E[b], E[c]).T  # column 16 a + 4 b + c: the basis product
    T.setflags(write=False)
    return T


def _signs(inverted):
    """The diagonal of ``D`` (64,) for the streams ``inverted``."""
    d = [_CONJ if m in inverted else np.ones(4) for m in "ABC"]
    return np.einsum("a,b,c->abc", *d).ravel()


@dataclass(frozen=True)
class RotationFit:
    """The rotations of one hypothesis (its member without the robots' exchange).

    Attributes
    ----------
    cost : float
        Mean squared Frobenius distance per row, :math:`8(1 - u^\\top W u)` (0 on exact data).
    rows : int
        The rows it pairs.
    factors : tuple of ndarray, shape (4,)
        Unit quaternions of R_X, R_Y, R_Z.
    """

    cost: float
    rows: int
    factors: tuple

    @property
    def rotations(self):
        """R_X, R_Y, R_Z, each (3, 3)."""
        return tuple(matrix_from_quaternion(q) for q in self.factors)

    def sigma(self) -> float:
        """The per-axis rotation noise (rad) the cost amounts to: a small rotation of angle
        :math:`\\theta` is at squared Frobenius distance about :math:`2\\theta^2`, and
        :math:`E\\theta^2 = 3\\sigma^2`."""
        return float(np.sqrt(max(self.cost, 0.0) / 6.0))


class RotationScreen:
    """Rotation-only fits of a file's hypotheses, sharing one moment matrix per row pairing.

    Parameters
    ----------
    data : CalibrationData
        Its joint rows are used (as the hypotheses' scores use them).
    """

    def __init__(self, data):
        self.data = data
        self._q = tuple(quaternion_from_matrix(getattr(data, m)[:, :3, :3]) for m in "ABC")
        self.n = data.n
        self._moments = {}
        self._fits = {}

    def moment(self, lag_stream="", lag=0):
        """``M`` (64, 64) and the row count for a pairing (cached)."""
        key = (lag_stream, lag)
        if key not in self._moments:
            qA, qB, qC = _lagged(*self._q, lag_stream, lag)
            z = np.einsum("na,nb,nc->nabc", qA, qB, qC).reshape(len(qA), DIM)
            self._moments[key] = (z.T @ z / len(z), len(z))
        return self._moments[key]

    def fits(self, keys, starts=None) -> list:
        """The rotations of the hypotheses ``keys``, each ``(inverted, lag_stream, lag)``: the
        streams inverted (of the member without the robots' exchange) and the pairing.

        Parameters
        ----------
        keys : list of tuple
        starts : list of RotationFit, optional
            Per key a nearby fit (the same inversions without the lag): the alternating steps
            from its factors instead of the rounded leading eigenvector.

        Returns
        -------
        list of RotationFit
            Cached per key and kind of start.
        """
        warm = starts is not None
        todo = [k for k in dict.fromkeys(keys) if (k, warm) not in self._fits]
        if todo:
            given = dict(zip(keys, starts)) if warm else {}
            W, rows = [], []
            for streams, lag_stream, lag in todo:
                M, r = self.moment(lag_stream, lag)
                S = _trilinear() * _signs(streams)  # T D
                W.append(S @ M @ S.T)
                rows.append(r)
            W = np.array(W)
            with single_thread():
                if warm:  # product vectors see W alone; the projection is for eigenvectors
                    f0 = np.array([given[k].factors for k in todo])
                else:
                    from scipy.linalg import eigh  # here: relax.quality imports this module

                    W = project_L(W)
                    top = [DIM - 1, DIM - 1]
                    V = [eigh(w, subset_by_index=top, driver="evr")[1][:, 0] for w in W]
                    f0 = round_products(np.array(V))
                f, _ = maximize_products(W, f0, max_iter=WARM_SWEEPS if warm else SWEEPS)
            u = np.einsum("ha,hb,hc->habc", f[:, 0], f[:, 1], f[:, 2]).reshape(len(todo), DIM)
            cost = 8.0 * (1.0 - np.einsum("hi,hij,hj->h", u, W, u))
            for k, c, r, fk in zip(todo, cost, rows, f):
                self._fits[(k, warm)] = RotationFit(float(c), r, tuple(fk))
        return [self._fits[(k, warm)] for k in keys]

    def inversions(self) -> dict:
        """``{which: Estimate}`` for the seven inversions of the file's streams (``which`` a tuple
        such as ``("A", "C")``): the screen's rotations, then the translations by linear least
        squares (:func:`relax.translation.solve_translations`); the table of
        :func:`relax.diagnostics.check_conventions` at once. An inversion whose translations the
        rotations leave undetermined is missing."""
        whiches = [w for k in range(1, 4) for w in itertools.combinations("ABC", k)]
        out = {}
        for which, fit in zip(whiches, self.fits([("".join(w), "", 0) for w in whiches])):
            d = inverted(self.data, which)
            try:
                Ts = solve_translations(d.A, d.B, d.C, *fit.rotations)
            except (ValueError, np.linalg.LinAlgError):
                continue
            out[which] = Estimate(*Ts, method="lift", diagnostics={"cost": fit.cost * fit.rows})
        return out
