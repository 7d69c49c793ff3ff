r"""A polynomial surrogate of the ML objective over SE(3)^3 and its lift (145 entries).

Surrogate
---------
With per-measurement weights from the refiner's noise model at the estimate
(:func:`relax.sdp.se3_relax.surrogate_weights`: :math:`\sigma_{r,i}` the per-axis rotation
standard deviation of residual i, :math:`W_i` the whitening of its translation part in {B1}),

.. math::

    f(X, Y, Z) = \sum_i \frac{\|R_{A_i} R_X R_{B_i} - R_Y R_{C_i} R_Z\|_F^2}{2\sigma_{r,i}^2}
               + \|W_i\,(t(A_i X B_i) - t(Y C_i Z))\|^2

(:func:`weighted_cost_matrix`; :func:`cost_matrix` is the special case of one pair of B's
scales, :math:`W_i = I/\sigma_t`). Left-multiplying by :math:`(A_i X)^{-1}` shows these are
B's residuals: the chordal distance
:math:`\|R_B - \hat R_B\|_F^2 = 4(1 - \cos\theta) = 2\theta^2(1 - \theta^2/12 + \dots)` and the
translation difference :math:`R_{A_i X \hat B_i} v_i` to first order. The ML cost
(:mod:`relax.refiner`, ``"ml"``) is :math:`\sum_i \xi_i^\top \Sigma_i^{-1} \xi_i` of the tangent
residual :math:`\xi_i = \log(B_i^{-1}\hat B_i)`. Exactly how the two differ: (i) chordal instead
of geodesic rotation distance, :math:`O(\theta^2)` relative; (ii) the translation difference
instead of :math:`v_i = V(\omega)^{-1}\ldots`, first order; (iii) :math:`\Sigma_i` made block
diagonal (the rotation-translation correlation that A's and C's rotation noise create through
the lever arms is dropped) and its rotation block replaced by its mean variance (isotropic, so
the chordal form can carry it); (iv) :math:`\Sigma_i` and the rotation inside :math:`W_i` are
evaluated at the estimate, fixed while X, Y, Z vary. Measured at n = 120, paper noise, at the
truth: surrogate 764.7, ML with block-diagonal :math:`\Sigma_i` 766.7, full ML 725.6.

Lift (why this one)
-------------------
The residuals are linear in

.. math::

    z = [h;\ r_X;\ t_X;\ r_Y;\ t_Y;\ r_Z;\ t_Z;\ p],\quad
    p_{abcd} = (R_Y)_{ab}\,(T_Z)_{cd},\quad T_Z = [R_Z\ t_Z] \ (3\times 4),

(row-major vecs, translations in units of a length ``L`` so that all entries are O(1)), because
A X B is linear in X and Y C Z is bilinear in (R_Y, T_Z): 1 + 12 + 12 + 12 + 108 = 145 entries,
and :math:`f = z^\top Q z` with a 145 x 145 Q that depends on the data once (not on n). Rotation
matrices, not quaternions, are lifted: :math:`R` has no sign, and h (with :math:`h^2 = 1`)
homogenises, so :math:`z z^\top` is the same for :math:`\pm z` — sign-free like the
quaternion-tensor lift. A quaternion lift of the translation terms needs degree 2 in each of
three quaternions times a translation (more than 145 entries); the product of a rotation with a
*pose* (108) is the least that makes the bilinear Y C Z linear.

Constraint sets (``A_k``, with :math:`\langle A_k, zz^\top\rangle = b_k`, ``b_0 = 1``):

``"default"`` (169 default rows)
    :math:`h^2 = 1`; for each rotation row and column orthogonality and handedness (20 each after
    the one dependent trace row is removed); the linking :math:`h\,p_{abcd} = (R_Y)_{ab}(T_Z)_{cd}`.
``"redundant"`` (3049 redundant rows: the default ones and 2880 hand-derived rows)
    commutation of the products (:math:`p_{abcd}(R_Y)_{a'b'} = p_{a'b'cd}(R_Y)_{ab}` and
    :math:`p_{abcd}(T_Z)_{c'd'} = p_{abc'd'}(T_Z)_{cd}`), the orthogonality of R_Y and R_Z carried
    into p (:math:`\sum_b p_{abcd}(R_Y)_{a'b} = \delta_{aa'} h (T_Z)_{cd}` and the like), and the
    quadratic forms of p (:math:`\sum_b p_{abcd}p_{a'bc'd'} = \delta_{aa'}(T_Z)_{cd}(T_Z)_{c'd'}`,
    columns of R_Y and R_Z likewise).
``"learned"`` (AutoTight-style)
    the default set plus the quadratic identities found numerically on samples of the feasible
    set, variable group by variable group (:func:`learned_constraints`).

References
----------
F. Dümbgen, C. Holmes, B. Agro, T. D. Barfoot, "Toward globally optimal state estimation using
automatically tightened semidefinite relaxations", IEEE T-RO 40, 2024 (AutoTight).
https://doi.org/10.1109/TRO.2024.3454570
"""

from __future__ import annotations

from functools import cache

import numpy as np
import scipy.sparse as sp

from ..so3 import hat

__all__ = [
    "DIM",
    "lift_vector",
    "cost_matrix",
    "gram",
    "weighted_residual_matrices",
    "weighted_cost_matrix",
    "constraints",
    "constraint_rows",
    "learned_constraints",
    "tangent_jacobian",
    "SETS",
]

DIM = 145
SETS = ("default", "redundant", "learned")
H, RX, TX, RY, TY, RZ, TZ, P = 0, 1, 10, 13, 22, 25, 34, 37


def _p(a, b, c, d):
    return P + ((3 * a + b) * 3 + c) * 4 + d


def _tz(c, d):  # entry (c, d) of T_Z = [R_Z t_Z]
    return RZ + 3 * c + d if d < 3 else TZ + c


def lift_vector(X, Y, Z, L):
    """``z`` (145,) of three poses (4, 4), translations divided by ``L`` (m)."""
    TZm = np.c_[Z[:3, :3], Z[:3, 3] / L]
    p = np.einsum("ab,cd->abcd", Y[:3, :3], TZm).ravel()
    parts = [[1.0], X[:3, :3].ravel(), X[:3, 3] / L, Y[:3, :3].ravel(), Y[:3, 3] / L]
    return np.concatenate(parts + [Z[:3, :3].ravel(), Z[:3, 3] / L, p])


def residual_matrices(data, L, sigma_r, sigma_t):
    """``M`` (n, 12, 145) with the weighted residuals ``M_i z`` (9 rotation, 3 translation)."""
    RA, RB, RC = (T[:, :3, :3] for T in (data.A, data.B, data.C))
    tA, tB, tC = (T[:, :3, 3] for T in (data.A, data.B, data.C))
    n = data.n
    M = np.zeros((n, 12, DIM))
    wr, wt = 1.0 / (np.sqrt(2.0) * sigma_r), 1.0 / sigma_t
    rot = M[:, :9].reshape(n, 3, 3, DIM)  # (a, d) entry of the rotation residual
    rot[..., RX : RX + 9] = wr * np.einsum("naj,nkd->nadjk", RA, RB).reshape(n, 3, 3, 9)
    pr = np.zeros((n, 3, 3, 3, 3, 3, 4))  # (a, d) <- p[a', b, c, d'] R_C[b, c]
    for a in range(3):
        for d in range(3):
            pr[:, a, d, a, :, :, d] = -wr * RC
    rot[..., P:] = pr.reshape(n, 3, 3, 108)
    tr = M[:, 9:]
    tr[..., RX : RX + 9] = wt * np.einsum("naj,nk->najk", RA, tB).reshape(n, 3, 9)
    tr[..., TX : TX + 3] = wt * L * RA
    tr[..., H] = wt * tA
    tr[..., TY : TY + 3] = -wt * L * np.eye(3)
    tr[..., RY : RY + 9] = -wt * np.einsum("ab,nk->nabk", np.eye(3), tC).reshape(n, 3, 9)
    pt = np.zeros((n, 3, 3, 3, 3, 4))
    for a in range(3):
        pt[:, a, a, :, :, 3] = -wt * L * RC
    tr[..., P:] = pt.reshape(n, 3, 108)
    return M


def cost_matrix(data, L, sigma_r, sigma_t):
    """``Q`` (145, 145): ``f = z^T Q z`` (the surrogate above, one scale pair for all rows)."""
    return gram(residual_matrices(data, L, sigma_r, sigma_t))


def weighted_residual_matrices(data, L, rotation_sd, translation_whitening):
    r"""``M`` (n, 12, 145) with each measurement's own weights (``M_i z`` its weighted residual).

    Parameters
    ----------
    data : CalibrationData
    L : float
        The lift's length unit (m).
    rotation_sd : ndarray, shape (n,)
        Per-axis rotation standard deviation (rad) of each residual: the rotation rows of
        measurement i are divided by :math:`\sqrt 2\,\sigma_{r,i}`.
    translation_whitening : ndarray, shape (n, 3, 3)
        :math:`W_i` with :math:`W_i^\top W_i` the inverse covariance of the translation
        difference :math:`t(A_i X B_i) - t(Y C_i Z)` (base frame {B1}, m).
    """
    M = residual_matrices(data, L, 1.0 / np.sqrt(2.0), 1.0)
    M[:, :9] /= (np.sqrt(2.0) * np.asarray(rotation_sd, float))[:, None, None]
    M[:, 9:] = np.asarray(translation_whitening, float) @ M[:, 9:]
    return M


def weighted_cost_matrix(data, L, rotation_sd, translation_whitening):
    """``Q`` (145, 145) of :func:`weighted_residual_matrices` (same parameters)."""
    return gram(weighted_residual_matrices(data, L, rotation_sd, translation_whitening))


def gram(M):
    """``Q = M^T M`` (d, d) of stacked residual matrices ``M`` (..., d), exactly symmetric."""
    M = np.asarray(M)
    M = M.reshape(-1, M.shape[-1])
    Q = M.T @ M
    return 0.5 * (Q + Q.T)


def tangent_jacobian(X, Y, Z, L):
    """``dz / dxi`` (145, 18) for right perturbations ``T exp(xi^)``, ``xi = (w, v)`` per pose."""
    J = np.zeros((DIM, 18))
    for k, (T, r, t) in enumerate(((X, RX, TX), (Y, RY, TY), (Z, RZ, TZ))):
        R = T[:3, :3]
        for e in range(3):
            J[r : r + 9, 6 * k + e] = (R @ hat(np.eye(3)[e])).ravel()
            J[t : t + 3, 6 * k + 3 + e] = R[:, e] / L
    dRY = J[RY : RY + 9].reshape(3, 3, 18)
    TZm = np.c_[Z[:3, :3], Z[:3, 3] / L]
    dTZ = np.concatenate([J[RZ : RZ + 9].reshape(3, 3, 18), J[TZ : TZ + 3].reshape(3, 1, 18)], 1)
    dp = np.einsum("abk,cd->abcdk", dRY, TZm) + np.einsum("ab,cdk->abcdk", Y[:3, :3], dTZ)
    J[P:] = dp.reshape(108, 18)
    return J


class _Builder:
    """Constraints as sparse symmetric matrices: terms ``c z_i z_j``; ``rhs`` 1 only for h^2."""

    def __init__(self, dim=DIM):
        self.rows, self.cols, self.vals, self.k, self.dim = [], [], [], 0, dim

    def add(self, terms):
        d = self.dim
        for c, i, j in terms:
            self.rows += [self.k, self.k]
            self.cols += [i * d + j, j * d + i]
            self.vals += [0.5 * c, 0.5 * c]
        self.k += 1

    def matrix(self):
        """(k, dim * dim) sparse, row k the row-major flattening of A_k."""
        d = self.dim
        return sp.csr_matrix((self.vals, (self.rows, self.cols)), shape=(self.k, d * d))


def _rotation_rows(b, off):
    def at(i, j):
        return off + 3 * i + j

    for x in range(3):
        for y in range(x, 3):
            d = [(-1.0, H, H)] if x == y else []
            b.add([(1.0, at(x, j), at(y, j)) for j in range(3)] + d)  # rows
            if (x, y) != (2, 2):  # the traces of R R^T and R^T R agree: one is dependent
                b.add([(1.0, at(j, x), at(j, y)) for j in range(3)] + d)  # columns
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        for c in range(3):  # column handedness c_i x c_j = h c_k
            c1, c2 = (c + 1) % 3, (c + 2) % 3
            b.add([(1.0, at(c1, i), at(c2, j)), (-1.0, at(c2, i), at(c1, j)), (-1.0, H, at(c, k))])


def _default(b):
    b.add([(1.0, H, H)])
    for off in (RX, RY, RZ):
        _rotation_rows(b, off)
    product_linking(b, RY, _tz, _p)


def _redundant(b):
    product_redundant(b, RY, RZ, _tz, _p)


def product_linking(b, r1, tz, p, ncols=4):
    r"""The linking rows :math:`h\,p_{abcd} = (R_1)_{ab} (T_2)_{cd}` of one product block.

    Parameters
    ----------
    b : _Builder
    r1 : int
        Offset of :math:`\mathrm{vec} R_1` (row-major) in the lift.
    tz, p : callable
        ``tz(c, d)``: the lift index of entry (c, d) of :math:`T_2 = [R_2\ t_2]`;
        ``p(a, b, c, d)``: that of the product entry.
    ncols : int
        Columns of :math:`T_2`: 4 (a pose), 3 (a rotation alone).
    """
    for a in range(3):
        for bb in range(3):
            for c in range(3):
                for d in range(ncols):
                    b.add([(1.0, H, p(a, bb, c, d)), (-1.0, r1 + 3 * a + bb, tz(c, d))])


def product_redundant(b, r1, r2, tz, p, ncols=4):
    r"""The redundant rows of one product block :math:`R_1 \otimes T_2` (module docstring):
    commutation, the orthogonality of both rotations carried into it, its quadratic forms.
    Parameters as :func:`product_linking`; ``r2`` the offset of :math:`\mathrm{vec} R_2`."""
    ab = [(a, c) for a in range(3) for c in range(3)]
    cd = [(c, d) for c in range(3) for d in range(ncols)]
    for i, (a, bb) in enumerate(ab):  # commutation
        for a2, b2 in ab[i + 1 :]:
            for c, d in cd:
                y1, y2 = r1 + 3 * a + bb, r1 + 3 * a2 + b2
                b.add([(1.0, p(a, bb, c, d), y2), (-1.0, p(a2, b2, c, d), y1)])
        for j, (c, d) in enumerate(cd):
            for c2, d2 in cd[j + 1 :]:
                b.add([(1.0, p(a, bb, c, d), tz(c2, d2)), (-1.0, p(a, bb, c2, d2), tz(c, d))])
    for a in range(3):  # orthogonality of R_1 (rows, columns) carried into p, times h
        for a2 in range(3):
            for c, d in cd:
                dlt = [(-1.0, H, tz(c, d))] if a == a2 else []
                b.add([(1.0, p(a, j, c, d), r1 + 3 * a2 + j) for j in range(3)] + dlt)
                b.add([(1.0, p(j, a, c, d), r1 + 3 * j + a2) for j in range(3)] + dlt)
    for a, bb in ab:  # orthogonality of R_2 carried into p, times h
        for x in range(3):
            for y in range(3):
                dlt = [(-1.0, H, r1 + 3 * a + bb)] if x == y else []
                b.add([(1.0, p(a, bb, j, x), r2 + 3 * j + y) for j in range(3)] + dlt)
                b.add([(1.0, p(a, bb, x, j), r2 + 3 * y + j) for j in range(3)] + dlt)
    for a in range(3):  # quadratic forms of p: rows and columns of R_1
        for a2 in range(a, 3):
            for j, (c, d) in enumerate(cd):
                for c2, d2 in cd[j:]:
                    dlt = [(-1.0, tz(c, d), tz(c2, d2))] if a == a2 else []
                    b.add([(1.0, p(a, k, c, d), p(a2, k, c2, d2)) for k in range(3)] + dlt)
                    b.add([(1.0, p(k, a, c, d), p(k, a2, c2, d2)) for k in range(3)] + dlt)
    for i, (a, bb) in enumerate(ab):  # quadratic forms of p: columns and rows of R_2
        for a2, b2 in ab[i:]:
            y = [(-1.0, r1 + 3 * a + bb, r1 + 3 * a2 + b2)]
            for x in range(3):
                for x2 in range(x, 3):
                    dlt = y if x == x2 else []
                    b.add([(1.0, p(a, bb, k, x), p(a2, b2, k, x2)) for k in range(3)] + dlt)
                    b.add([(1.0, p(a, bb, x, k), p(a2, b2, x2, k)) for k in range(3)] + dlt)


@cache
def constraints(name="default"):
    """Constraint set ``name`` as a sparse (k, 145 * 145) matrix; row 0 is ``h^2 = 1``.

    ``k`` is :func:`constraint_rows`; the counts written in the docstrings and docs are checked
    against it (``tests/unit/relax/test_sdp_se3.py``).
    """
    if name not in SETS:
        raise ValueError(f"Expected a constraint set in {SETS}, got {name!r}")
    b = _Builder()
    _default(b)
    if name == "redundant":
        _redundant(b)
    A = b.matrix()
    if name == "learned":
        A = sp.vstack([A, learned_constraints()]).tocsr()
    return A


def constraint_rows(name="default"):
    """The number of rows ``k`` of constraint set ``name`` (counted, never written by hand)."""
    return int(constraints(name).shape[0])


def _random_poses(rng, k):
    from ..so3 import exp_so3

    out = []
    for _ in range(k):
        T = np.eye(4)
        T[:3, :3] = exp_so3(rng.normal(size=3) * 2.0)
        T[:3, 3] = rng.normal(size=3)
        out.append(T)
    return out


@cache
def learned_constraints(seed=0, tol=1e-9):
    r"""AutoTight-style redundant constraints: the quadratic identities of feasible samples.

    For each variable group ``G`` (``h``, R_Y, T_Z and the 12 entries ``p_{ab..}`` of one
    ``(a, b)``: 34 entries, 595 monomials :math:`z_i z_j`), sample feasible ``z`` (random
    poses), stack the monomial rows and take the null space (SVD): every vector there is a
    quadratic identity on the feasible set restricted to ``G``. Returned as sparse (k, 145 * 145)
    rows like
    :func:`constraints`; the default rows they repeat are not removed (the certificate takes
    minimum-norm multipliers and tolerates dependent rows).
    """
    rng = np.random.default_rng(seed)
    rows = []
    for a in range(3):
        for b in range(3):
            group = [_p(a, b, c, d) for c in range(3) for d in range(4)]
            G = np.r_[H, RY : RY + 9, RZ : RZ + 9, TZ : TZ + 3, group]
            rows += _null_rows(G, rng, tol)
    return sp.vstack(rows).tocsr()


def _null_rows(G, rng, tol):
    """Quadratic identities on the entries ``G`` of feasible ``z``: sparse rows (1, 145 * 145)."""
    rows = []
    iu, ju = np.triu_indices(G.size)
    samples = []
    for _ in range(iu.size + 100):
        X, Y, Z = _random_poses(rng, 3)
        z = lift_vector(X, Y, Z, 1.0)[G]
        samples.append(z[iu] * z[ju])
    S = np.array(samples)
    _, s, Vt = np.linalg.svd(S, full_matrices=True)
    null = Vt[np.sum(s > tol * s[0]) :]
    for v in null:
        v = np.where(np.abs(v) > 1e-10, v, 0.0)
        M = np.zeros((DIM, DIM))
        M[G[iu], G[ju]] += 0.5 * v
        M[G[ju], G[iu]] += 0.5 * v
        rows.append(sp.csr_matrix(M.reshape(1, -1)))
    return rows
