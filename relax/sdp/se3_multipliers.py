r"""Lagrange multipliers that certify a stationary point of the SE(3) surrogate, if any do.

At a local optimum :math:`z^\star` of :math:`\min z^\top Q z` over the lifted poses, every
multiplier vector :math:`\theta` with :math:`S(\theta) z^\star = 0`,
:math:`S(\theta) = Q - \sum_k \theta_k A_k`, lies on the affine space
:math:`\theta_0 + \mathrm{null}(J)` (:math:`J` the matrix with columns :math:`A_k z^\star`).
The point is globally optimal for the relaxation exactly when some such :math:`\theta` makes
:math:`S` positive semidefinite; since :math:`S z^\star = 0` there, that is
:math:`\lambda_{\min}(P^\top D^{-1} S D^{-1} P) \ge 0` with :math:`P` a basis of the
complement of :math:`D z^\star` and :math:`D` the diagonal balancing (:math:`D_{ii} =
\sqrt{Q_{ii}}`, floored). The minimum-norm :math:`\theta` (:func:`minimum_norm`) is one
arbitrary point of that space (measured: indefinite at the paper's noise); :func:`search`
maximises the smallest eigenvalue over the whole space, a concave function, through its smooth
soft-min :math:`-\beta^{-1}\log\sum_i e^{-\beta\lambda_i}` (gradient
:math:`\sum_i w_i v_i v_i^\top` mapped back through the :math:`A_k`) by L-BFGS with
:math:`\beta` = 30 (6 iterations), then 3e5 and 3e6 (:data:`BETAS`), the free directions
kept by projecting onto :math:`\mathrm{null}(J)`. It stops as soon as the smallest eigenvalue
is positive (a certificate), so a certified point costs a handful of eigendecompositions. It
is a first-order search: when it ends negative, no certificate was *found*, which is not a
proof that none exists. :func:`dual_check` runs the minimum-norm point and the search, and
:func:`bound_from_multipliers` turns any multipliers into a bound valid on the workspace (see
:mod:`relax.sdp.se3_relax`).

References
----------
E. Wise, M. Giamou, S. Khoubyarian, A. Grover, J. Kelly, "Certifiably optimal monocular hand-eye
calibration", IEEE MFI 2020 (the certificate from the stationarity multipliers).
https://doi.org/10.1109/MFI49285.2020.9235219
A. S. Lewis, M. L. Overton, "Eigenvalue optimization", Acta Numerica 5, 1996 (the smallest
eigenvalue of an affine matrix function is concave; smoothing by the soft-min).
https://doi.org/10.1017/S0962492900002646
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import eigh, lapack
from scipy.optimize import minimize

from .se3_lift import DIM, TX, TY, TZ
from .se3_lift import P as P_OFFSET

__all__ = [
    "Stationarity",
    "minimum_norm",
    "search",
    "positive_definite",
    "smallest_eigenvalue",
    "BETAS",
    "RANK_TOL",
    "dual_check",
    "bound_from_multipliers",
]

#: Singular values of J below this fraction of the largest count as zero (rank decision).
RANK_TOL = 1e-10
#: Soft-min sharpness of the successive L-BFGS stages (relative to the spectrum's scale), each
#: optionally with its own iteration cap ``(beta, cap)``. A short smooth stage certifies the
#: easy cases in a handful of evaluations (n >= 20 at the paper's noise: 5-8, as before); the
#: sharp stages resolve the cluster of near-zero eigenvalues that Q's null space leaves at small
#: n (n = 10: 120 residual rows for the 144 complement directions), where the former smooth
#: stages (30, 300, 3000) spent every evaluation and certified none (measured: 0/12 at n = 10
#: before, 12/12 after, on the same data sets).
BETAS = ((30.0, 6), 3e5, 3e6)


class Stationarity:
    """The affine space of multipliers that make ``z`` stationary, and the reduced matrix map.

    Every map is O(145^2) or a sparse product: ``P = D^-1 H[:, 1:]`` with ``H`` a Householder
    reflection, so ``P^T S P`` is ``D^-1 S D^-1`` updated by rank two (no 145^3 product), and
    null(J) is applied through ``J`` itself and its 145 x 145 Gram matrix (no dense basis).

    Parameters
    ----------
    Q : ndarray, shape (145, 145)
    A : scipy.sparse matrix, shape (k, 145 * 145)
        Constraint rows, row 0 ``h^2 = 1``.
    z : ndarray, shape (145,)
        The lifted local optimum.
    Qz : ndarray, shape (145,), optional
        ``Q z`` computed as ``M^T (M z)`` from the weighted residuals: ``Q @ z`` sums entries of
        size 1e6 to a small gradient and loses about six digits of the multipliers to rounding.
    """

    def __init__(self, Q, A, z, Qz=None):
        self.Q, self.A, self.z = Q, A, z
        self.dim = dim = Q.shape[
            0
        ]  # 145 for A X B = Y C Z; any chain's lift (relax.sdp.chain_lift)
        self.Qz = Q @ z if Qz is None else np.asarray(Qz, float)
        coo = A.tocoo()
        i, j = np.divmod(coo.col, dim)
        # Column k of J is A_k z (A_k symmetric, so row or column action agree).
        self.J = sp.csr_matrix((coo.data * z[j], (i, coo.row)), shape=(dim, A.shape[0]))
        self._JT = self.J.T.tocsr()
        # range(J^T) from the 145 x 145 Gram matrix J J^T = U s^2 U^T: the projector onto it is
        # J^T U s^-2 U^T J (a dense SVD of J, 145 x k for the 3049 redundant rows, took 110 ms
        # against 3 ms).
        w, U = np.linalg.eigh((self.J @ self._JT).toarray())
        keep = w > RANK_TOL**2 * w[-1]
        self._s2 = w[keep]
        self._U = U[:, keep]
        self._AT = A.T.tocsr()  # S(theta) = Q - reshape(A^T theta): a row-major sparse product
        d = np.sqrt(np.maximum(np.diag(Q), 0.0))
        self.d = np.maximum(d, 1e-3 * d.max())  # R_Z, t_Z enter Q only through p: floored
        self._idd = 1.0 / np.outer(self.d, self.d)
        self._h = _householder(z * self.d)
        self.P = _reflect_columns(self._h)[:, 1:] / self.d[:, None]  # (145, 144): D^-1 P

    def minimum_norm(self):
        """The minimum-norm solution of ``J theta = Q z``, shape (k,)."""
        return self._JT @ (self._U @ ((self._U.T @ self.Qz) / self._s2))

    def project(self, u):
        """``u`` projected onto null(J) (the free directions)."""
        return u - self._JT @ (self._U @ ((self._U.T @ (self.J @ u)) / self._s2))

    def matrix(self, theta):
        """``S(theta)``, shape (145, 145), symmetrised."""
        S = self.Q - (self._AT @ theta).reshape(self.dim, self.dim)
        return 0.5 * (S + S.T)

    def reduced(self, theta):
        """``P^T D^-1 S(theta) D^-1 P``, shape (144, 144)."""
        return _reflect(self.matrix(theta) * self._idd, self._h)[1:, 1:]

    def gradient(self, W):
        """d <W, reduced(theta)> / d theta for a symmetric ``W`` (144, 144), shape (k,)."""
        G = np.zeros((self.dim, self.dim))
        G[1:, 1:] = W
        G = _reflect(G, self._h) * self._idd  # P W P^T
        return -(self.A @ G.ravel())


def _householder(v):
    """Unit ``w`` with ``H = I - 2 w w^T`` mapping ``e_0`` to ``-+v / |v|`` (Householder)."""
    u = v / np.linalg.norm(v)
    w = u.copy()
    w[0] += -1.0 if u[0] < 0 else 1.0  # u -+ e_0, the larger of the two, for stability
    return w / np.linalg.norm(w)


def _reflect_columns(w):
    """``H = I - 2 w w^T``, shape (145, 145): its columns 1.. span the complement of ``v``."""
    return np.eye(w.size) - 2.0 * np.outer(w, w)


def _reflect(M, w):
    """``H M H`` for a symmetric ``M`` and ``H = I - 2 w w^T``: a rank-two update, O(145^2)."""
    g = M @ w
    g2 = 2.0 * g - 2.0 * (w @ g) * w  # H M H = M - w g2^T - g2 w^T
    return M - np.outer(w, g2) - np.outer(g2, w)


def positive_definite(R):
    """Whether Cholesky factorises ``R`` (a PSD test at a tenth of an eigendecomposition's cost)."""
    return lapack.dpotrf(R, lower=1, clean=0)[1] == 0


def smallest_eigenvalue(R):
    """The smallest eigenvalue of a symmetric ``R`` (LAPACK's subset solver, no vectors)."""
    return float(eigh(R, eigvals_only=True, subset_by_index=[0, 0], check_finite=False)[0])


def minimum_norm(st):
    """(theta, smallest eigenvalue of the reduced matrix) of the minimum-norm multipliers."""
    theta = st.minimum_norm()
    return theta, smallest_eigenvalue(st.reduced(theta))


#: Soft-min weights below this fraction of the largest leave their eigenvectors out of the
#: gradient (at the first stage's beta they are the eigenvalues above about half the scale).
WEIGHT_FLOOR = 1e-17


def search(st, theta0=None, betas=None, max_iter=400, max_evaluations=600, eig=None):
    """Multipliers maximising the reduced smallest eigenvalue; stops once it is positive.

    Each evaluation first tries a Cholesky factorisation of the reduced matrix: when it
    succeeds the matrix is positive definite, a certificate, and the search stops without an
    eigendecomposition.

    Parameters
    ----------
    st : Stationarity
    theta0 : ndarray, shape (k,), optional
        A start on the affine space (default its minimum-norm point).
    betas : sequence of float or (float, int), optional
        Soft-min sharpness per stage, relative to the reduced matrix's largest |eigenvalue|,
        each optionally with its iteration cap; default :data:`BETAS`.
    max_iter : int
        L-BFGS iterations per stage without its own cap.
    max_evaluations : int
        Evaluations of the reduced matrix in all (measured: 200 in 0.63 s CPU at load 3-5;
        the start counts twice, as before its eigendecomposition was shared): the search gives
        up after these.
    eig : (ndarray, ndarray), optional
        ``np.linalg.eigh`` of ``st.reduced(theta0)``, when the caller has it.

    Returns
    -------
    theta : ndarray, shape (k,)
    lam : float
        Smallest eigenvalue of the reduced matrix at ``theta``.
    evaluations : int
    """
    theta0 = st.minimum_norm() if theta0 is None else theta0
    w0, V0 = np.linalg.eigh(st.reduced(theta0)) if eig is None else eig
    scale = float(np.abs(w0).max())
    betas = BETAS if betas is None else betas
    best = [float(w0[0]), theta0]
    count = [1]

    class _Done(Exception):
        pass

    def value(u, beta):
        theta = theta0 + st.project(u)
        count[0] += 1
        if not u.any():  # the start: its eigendecomposition is known
            w, V = w0 / scale, V0
        else:
            R = st.reduced(theta)
            if positive_definite(R):
                best[:] = [smallest_eigenvalue(R), theta]
                raise _Done
            w, V = np.linalg.eigh(R / scale)
        if w[0] * scale > best[0]:
            best[:] = [float(w[0] * scale), theta]
        if w[0] > 0 or count[0] >= max_evaluations:
            raise _Done
        e = np.exp(-beta * (w - w[0]))
        p = e / e.sum()
        soft = w[0] - np.log(e.sum()) / beta
        m = int(np.count_nonzero(p > WEIGHT_FLOOR * p[0]))  # p falls with w: the first m count
        grad = st.project(st.gradient((V[:, :m] * p[:m]) @ V[:, :m].T) / scale)
        return -soft, -grad

    if best[0] > 0:
        return theta0, best[0], 1
    u = np.zeros_like(theta0)
    try:
        for beta in betas:
            beta, cap = beta if isinstance(beta, tuple) else (beta, max_iter)
            res = minimize(
                value,
                u,
                args=(beta,),
                jac=True,
                method="L-BFGS-B",
                options={"maxiter": cap, "gtol": 1e-14, "ftol": 1e-16},
            )
            u = res.x
    except _Done:
        pass
    return best[1], best[0], count[0]


def _zmax(L, radius):
    """Largest |z_i| over poses with translations within ``radius`` (m)."""
    r = radius / L
    zmax = np.ones(DIM)
    for off in (TX, TY, TZ):
        zmax[off : off + 3] = r
    zmax[P_OFFSET:] = np.tile(np.r_[1.0, 1.0, 1.0, r], 27)
    return zmax


def bound_from_multipliers(st, theta, L, radius, c=None, zmax=None):
    r"""Bound from multipliers ``theta``, valid for every feasible lift in the workspace.

    For every feasible ``z'``, :math:`f(z') = x^\top \tilde S x + \theta_0` with
    :math:`x = D z'`, :math:`\tilde S = D^{-1} S D^{-1}`. Split :math:`x = \alpha \hat z + w`
    (:math:`\hat z = Dz/\|Dz\|`, :math:`w \perp \hat z`): with :math:`a = \hat z^\top \tilde
    S \hat z`, :math:`b = \|P^\top \tilde S \hat z\|` (the stationarity residual) and
    :math:`c = \lambda_{\min}(P^\top \tilde S P)`,
    :math:`x^\top \tilde S x \ge a\alpha^2 - 2b|\alpha|\|w\| + c\|w\|^2 \ge \mu\|x\|^2`,
    :math:`\mu` the smaller eigenvalue of :math:`[[a, -b], [-b, c]]`. So the bound is
    :math:`\theta_0` when :math:`\mu \ge 0`, else :math:`\theta_0 + \mu \max\|Dz'\|^2`. ``a`` and
    ``b`` come from :math:`S z = Qz - J\theta` (accurate ``Qz``), not from an eigenvalue of the
    full matrix, whose rounding (1e-16 of its norm) times the workspace term is 1e-4 of the cost.

    Returns
    -------
    bound : float
    mu : float
    reduced : float
        ``c``, the smallest eigenvalue on the complement of the optimum (given, or computed).
    """
    if c is None:
        c = smallest_eigenvalue(st.reduced(theta))
    Dz = st.z * st.d
    nz = float(np.linalg.norm(Dz))
    v = (st.Qz - st.J @ theta) / st.d / nz  # S~ z^
    zh = Dz / nz
    a = float(zh @ v)
    b = float(np.linalg.norm(v - a * zh))
    mu = 0.5 * (a + c) - float(np.hypot(0.5 * (a - c), b))
    if mu >= 0:
        return float(theta[0]), mu, c
    zmax = _zmax(L, radius) if zmax is None else zmax
    tau = float(np.sum((st.d * zmax) ** 2))
    bound = float(theta[0] + mu * tau)
    delta = _shift(a, b, c, zh[0], float(np.linalg.norm(st.P[0] * st.d[0])))
    if delta is not None:  # theta_0 - delta d_0^2 makes the 2 x 2 matrix PSD: a better bound
        bound = max(bound, float(theta[0] - delta * st.d[0] ** 2))
    return bound, mu, c


def _shift(a, b, c, z0, p):
    r"""Smallest :math:`y \ge 0` that makes the 2 x 2 test PSD after :math:`\theta_0 \to
    \theta_0 - y d_0^2`, or None.

    That adds :math:`y e_0 e_0^\top` to :math:`\tilde S`: ``a`` grows by :math:`y z_0^2`, ``b``
    by at most :math:`y |z_0| p` (:math:`p = \|P^\top e_0\|`), ``c`` does not fall (Weyl), so
    :math:`(a + y z_0^2) c \ge (b + y|z_0|p)^2` suffices: a quadratic in ``y``.
    """
    if c <= 0:
        return None
    qa, qb, qc = -((z0 * p) ** 2), z0 * z0 * c - 2.0 * b * abs(z0) * p, a * c - b * b
    if qc >= 0:
        return 0.0
    disc = qb * qb - 4.0 * qa * qc
    if qb <= 0 or disc < 0:
        return None
    return (-qb + np.sqrt(disc)) / (2.0 * qa) if qa < 0 else -qc / qb


def dual_check(Q, A, z, L, radius, searched=True, max_evaluations=600, Qz=None, zmax=None):
    """Multipliers of stationarity at ``z`` (minimum-norm, then searched) and their bound.

    ``zmax`` (d,): the largest |z_i| on the workspace, default that of the 145-entry lift of
    A X B = Y C Z (a chain's lift gives its own, :meth:`relax.sdp.chain_lift.ChainLift.zmax`).

    Returns
    -------
    dict
        ``theta``, ``bound``, ``min_eigenvalue`` (``mu`` of :func:`bound_from_multipliers`),
        ``reduced_eigenvalue`` (on the complement of ``z``: >= 0 is a certificate),
        ``evaluations``.
    """
    st = Stationarity(Q, A, z, Qz)
    theta = st.minimum_norm()
    R = st.reduced(theta)
    evals = 1
    if positive_definite(R):  # certified at once: one eigenvalue for the record
        lam_r = smallest_eigenvalue(R)
    else:
        eig = np.linalg.eigh(R)  # the search starts from it
        lam_r = float(eig[0][0])
        if lam_r < 0 and searched:
            theta, lam_r, evals = search(st, theta, max_evaluations=max_evaluations, eig=eig)
    bound, lam, lam_r = bound_from_multipliers(st, theta, L, radius, lam_r, zmax)
    return {
        "theta": theta,
        "bound": bound,
        "min_eigenvalue": lam,
        "reduced_eigenvalue": lam_r,
        "evaluations": evals,
    }
