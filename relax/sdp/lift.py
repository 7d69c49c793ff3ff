r"""The quaternion-tensor lift of the joint rotation problem: data reduced to one 64 x 64 matrix.

With :math:`\|R_1 - R_2\|_F^2 = 8(1 - \langle q_1, q_2\rangle^2)` and
:math:`\langle q_A q_X q_B,\; q_Y q_C q_Z\rangle = m_i^\top u`,
:math:`u = q_X \otimes q_Y \otimes q_Z \in \mathbb R^{64}`,

.. math::

    f(R_X, R_Y, R_Z) = \sum_i \|R_{A_i} R_X R_{B_i} - R_Y R_{C_i} R_Z\|_F^2
                     = 8n\,(1 - u^\top W u), \qquad W = \tfrac1n \sum_i m_i m_i^\top .

The entries of :math:`U = u u^\top` depend only on the unordered index pair
of each factor, so :math:`U` is the image of :math:`10^3` moments and the cost
only sees the projection :math:`W_L` of :math:`W` onto that subspace
:math:`\mathcal L`. Its orthogonal complement :math:`\mathcal L^\perp`
(dimension 1080) holds the matrices whose quadratic form vanishes on every
product vector; :func:`complement_basis` gives an orthonormal basis of it,
built from the class structure: a class with one, two or four positions in
the upper triangle contributes zero, one or three contrasts.

Everything here is independent of n once ``W`` is formed, which is one
vectorised pass over the measurements.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from ..quaternion import (
    quaternion_from_matrix,
    quaternion_left_matrix,
    quaternion_multiply,
    quaternion_right_matrix,
)

__all__ = [
    "measurement_vectors",
    "quaternion_vectors",
    "cost_matrix",
    "moment_classes",
    "complement_basis",
    "project_L",
    "complement_matrix",
    "complement_coordinates",
    "complement_times",
    "product_vector",
    "rotation_cost",
]

DIM = 64
N_MOMENTS = 1000


def measurement_vectors(A, B, C):
    r"""The vectors :math:`m_i` (n, 64) of the lifted cost, one per measurement.

    They satisfy
    :math:`m_i^\top(q_X\otimes q_Y\otimes q_Z) = \langle q_A q_X q_B, q_Y q_C q_Z\rangle`.
    """
    return quaternion_vectors(*(quaternion_from_matrix(T[:, :3, :3]) for T in (A, B, C)))


def quaternion_vectors(qA, qB, qC):
    """:func:`measurement_vectors` from the unit quaternions (n, 4) of A, B and C."""
    P = quaternion_left_matrix(qA) @ quaternion_right_matrix(qB)  # q_A a q_B = P a
    E = np.eye(4)
    G = quaternion_multiply(
        quaternion_multiply(E[None, :, None, :], qC[:, None, None, :]), E[None, None]
    )
    return np.einsum("nri,njkr->nijk", P, G).reshape(len(qA), DIM)  # G[n, j, k] = e_j q_C e_k


def cost_matrix(A, B, C):
    """``W_L``, shape (64, 64): ``W = mean_i m_i m_i^T`` projected onto the moment subspace."""
    m = measurement_vectors(A, B, C)
    return project_L(m.T @ m / len(m))


@cache
def moment_classes():
    """Moment index (0..999) of each entry of the moment matrix, shape (64, 64), read-only."""
    pair = np.zeros((4, 4), int)
    pair[np.triu_indices(4)] = np.arange(10)
    pair = pair + np.triu(pair, 1).T
    digits = np.array(np.meshgrid(range(4), range(4), range(4), indexing="ij")).reshape(3, -1)
    mom = sum(pair[d[:, None], d[None, :]] * 10 ** (2 - f) for f, d in enumerate(digits))
    mom.setflags(write=False)
    return mom


def project_L(M):
    """Orthogonal projection of a symmetric (64, 64) matrix, or of a stack (..., 64, 64), onto
    the structured subspace.

    Each entry becomes the mean of its moment class.
    """
    mom = moment_classes().ravel()
    M = np.asarray(M, float)
    flat = M.reshape(-1, DIM * DIM)
    h = flat.shape[0]
    index = (mom[None] + N_MOMENTS * np.arange(h)[:, None]).ravel()
    sums = np.bincount(index, weights=flat.ravel(), minlength=N_MOMENTS * h)
    counts = np.bincount(mom, minlength=N_MOMENTS)
    return (sums.reshape(h, N_MOMENTS) / counts)[:, moment_classes()].reshape(M.shape)


@cache
def complement_basis():
    """Orthonormal basis of the complement as sparse entries.

    Returns
    -------
    k, p, q, c : ndarray
        Basis element ``k`` has the value ``c`` at ``(p, q)`` and ``(q, p)``
        (``p < q``); each element has unit Frobenius norm.
    """
    mom = moment_classes()
    p, q = np.triu_indices(DIM, 1)
    cls = mom[p, q]
    order = np.argsort(cls, kind="stable")
    p, q, cls = p[order], q[order], cls[order]
    ks, ps, qs, cs = [], [], [], []
    k = 0
    for start, stop in _runs(cls):
        size = stop - start
        for j in range(1, size):  # Helmert contrasts: orthonormal, orthogonal to the class mean
            coef = np.r_[np.ones(j), -j, np.zeros(size - j - 1)] / np.sqrt(j * (j + 1))
            nz = np.flatnonzero(coef)
            ks.append(np.full(nz.size, k))
            ps.append(p[start + nz])
            qs.append(q[start + nz])
            cs.append(coef[nz] / np.sqrt(2.0))  # the entry appears twice in the symmetric matrix
            k += 1
    out = tuple(np.concatenate(a) for a in (ks, ps, qs, cs))
    for a in out:
        a.setflags(write=False)
    return out


def _runs(sorted_labels):
    edges = np.flatnonzero(np.diff(sorted_labels)) + 1
    starts = np.r_[0, edges]
    stops = np.r_[edges, sorted_labels.size]
    return zip(starts, stops)


def complement_matrix(mu):
    """The symmetric (64, 64) matrix ``sum_k mu_k E_k`` of the complement."""
    k, p, q, c = complement_basis()
    # bincount: the same sums as np.add.at, in the same order, without its per-entry overhead
    N = np.bincount(p * DIM + q, weights=mu[k] * c, minlength=DIM * DIM).reshape(DIM, DIM)
    return N + N.T


def complement_coordinates(M):
    """Coordinates ``mu`` of the complement part of a symmetric (64, 64) matrix (its projection)."""
    k, p, q, c = complement_basis()
    return np.bincount(k, weights=2.0 * c * M[p, q], minlength=int(k.max()) + 1)


def complement_times(u):
    """The (64, 1080) matrix ``J`` with ``J mu = N(mu) u`` (dense: 0.5 MB, and its products cost
    less than scipy.sparse's construction did, 5 of 13 ms of the ``sdp`` initializer at n = 120)."""
    k, p, q, c = complement_basis()
    m = int(k.max()) + 1
    index = np.r_[p * m + k, q * m + k]
    vals = np.r_[c * u[q], c * u[p]]
    return np.bincount(index, weights=vals, minlength=DIM * m).reshape(DIM, m)


def product_vector(RX, RY, RZ):
    """``u = q_X (x) q_Y (x) q_Z`` of three rotations, shape (64,)."""
    qx, qy, qz = (quaternion_from_matrix(R) for R in (RX, RY, RZ))
    return np.kron(np.kron(qx, qy), qz)


def rotation_cost(A, B, C, RX, RY, RZ):
    r"""The joint rotation cost :math:`\sum_i \|R_{A_i} R_X R_{B_i} - R_Y R_{C_i} R_Z\|_F^2`."""
    D = A[:, :3, :3] @ RX @ B[:, :3, :3] - RY @ C[:, :3, :3] @ RZ
    return float(np.sum(D * D))
