r"""A Kronecker-style linear closed form for any chain with at most two unknowns per side.

Rotations. Each side :math:`K_0 V_1 K_1 \cdots V_p K_p` (:math:`K` known rotation products per
measurement, :math:`V` the unknown rotations as they appear, transposed where inverted) is linear
in the Kronecker product :math:`v_1 \otimes \cdots \otimes v_p` of the unknowns' entries
(:math:`v = \operatorname{vec} V`, row-major):

.. math::

    M_{ab} = \sum K_0[a, i_1]\, V_1[i_1, j_1]\, K_1[j_1, i_2] \cdots V_p[i_p, j_p]\, K_p[j_p, b].

The chain's rotation equations, nine per measurement, are then homogeneous linear in the lifted
vector of both sides' monomials (9 entries for one unknown, 81 for two; a side with no unknown
gives the right-hand side). Its null vector (the least singular one, with noise) holds every
unknown up to one common scale: a block of one unknown is :math:`\lambda v`, so
:math:`\lambda^3 = \det`; a block of two is :math:`\lambda v_1 v_2^\top` (rank one), split by an
SVD with each factor's sign fixed by :math:`\det V = 1`. Each is projected onto SO(3).

Translations. With the rotations fixed, a product's translation :math:`\sum_j R_1\cdots R_{j-1}
t_j` is linear in every unknown translation (an inverted factor contributes
:math:`-R_{\text{prefix}} R_U^\top t_U`): one linear least squares over every measurement.

It is exact on noise-free data (the tests check 1e-9) and the start of the ML refiner on noisy
data; with three or more unknowns on one side it refuses (the lift would have 729 entries).
It generalises the Kronecker closed form of :mod:`baselines.kronecker` (Wu et al. 2016's
lifting idea) to every chain.
"""

from __future__ import annotations

import numpy as np

from ..errors import DegenerateMotionError
from ..se3 import make_transform
from ..so3 import project_so3

__all__ = ["linear_closed_form", "minimum_measurements"]

_LETTERS = "abcdefgh"


def _rotations(f, streams):
    R = np.asarray(streams[f.name], dtype=float)[:, :3, :3]
    return R.swapaxes(-1, -2) if f.inverted else R


def _side_terms(side, streams, n):
    """The side as (coefficients (n, 3, 3, 9**p), monomial key) with p unknowns, p <= 2."""
    Ks, slots, K = [], [], np.broadcast_to(np.eye(3), (n, 3, 3))
    for f in side:
        if f.known:
            K = K @ _rotations(f, streams)
        else:
            Ks.append(K)
            slots.append((f.name, f.inverted))
            K = np.broadcast_to(np.eye(3), (n, 3, 3))
    Ks.append(K)
    p = len(slots)
    if p == 0:
        return K, ()
    if p == 1:
        coef = np.einsum("nai,njb->nabij", Ks[0], Ks[1]).reshape(n, 3, 3, 9)
    elif p == 2:
        coef = np.einsum("nai,njk,nlb->nabijkl", Ks[0], Ks[1], Ks[2]).reshape(n, 3, 3, 81)
    else:
        raise ValueError(
            f"Expected at most two unknowns on each side of the chain for the linear closed form, "
            f"got {p} ({', '.join(s for s, _ in slots)}); use the SDP initializer"
        )
    return coef, tuple(slots)


def minimum_measurements(chain) -> int:
    """The fewest measurements the rotation lift of ``chain`` can determine (nine equations
    each; the count :func:`linear_closed_form` refuses below)."""
    keys = [
        tuple((f.name, f.inverted) for f in side if not f.known)
        for side in (chain.left, chain.right)
    ]
    entries = sum(9 ** len(k) for k in dict.fromkeys(k for k in keys if k))
    homogeneous = all(keys)
    return -(-(entries - homogeneous) // 9)


def _rotation_solve(chain, streams, n):
    (cl, kl), (cr, kr) = (_side_terms(s, streams, n) for s in (chain.left, chain.right))
    blocks, cols = [], []
    rhs = np.zeros((n, 3, 3))
    for coef, key, sign in ((cl, kl, 1.0), (cr, kr, -1.0)):
        if not key:
            rhs -= sign * coef
            continue
        if key in blocks:
            cols[blocks.index(key)] = cols[blocks.index(key)] + sign * coef
        else:
            blocks.append(key)
            cols.append(sign * coef)
    M = np.concatenate(cols, axis=-1).reshape(9 * n, -1)
    sizes = [c.shape[-1] for c in cols]
    homogeneous = not np.any(rhs)
    need = -(-(M.shape[1] - homogeneous) // 9)
    if n < need:
        raise DegenerateMotionError(
            f"Expected at least {need} measurements for the linear closed form of "
            f"{chain.equation!r} (its lifted rotations have {M.shape[1]} entries, nine equations "
            f"each), got {n}"
        )
    if not homogeneous:
        x, *_ = np.linalg.lstsq(M, rhs.reshape(-1), rcond=None)
        s = np.linalg.svd(M, compute_uv=False)
        gap = s[-1] / s[0] if s[0] > 0 else 0.0
    else:
        _, s, Vt = np.linalg.svd(M, full_matrices=False)
        x = Vt[-1]
        gap = s[-2] / s[0] if s[0] > 0 and len(s) > 1 else 0.0
    if gap < 1e-10:
        raise DegenerateMotionError(
            f"The motions leave the rotations of {', '.join(chain.unknowns)} undetermined in "
            f"{chain.equation!r}: the linear system's null space is more than one-dimensional "
            f"(relative singular value {gap:.1e}); vary the rotation axes"
        )
    parts = np.split(x, np.cumsum(sizes)[:-1])
    return _extract(blocks, parts, homogeneous), {"singular_values": s[-3:].tolist(), "gap": gap}


def _extract(blocks, parts, homogeneous):
    """Each unknown's rotation from its block of the (scaled) solution."""
    lam = 1.0 if not homogeneous else None
    order = sorted(range(len(blocks)), key=lambda b: len(blocks[b]))  # single blocks fix lambda
    R = {}
    for b in order:
        key, v = blocks[b], parts[b]
        if len(key) == 1:
            V = v.reshape(3, 3)
            if lam is None:
                lam = np.cbrt(np.linalg.det(V))
            mats = [V / lam]
        else:
            M = v.reshape(9, 9)
            U, s, Wt = np.linalg.svd(M)
            V1 = U[:, 0].reshape(3, 3) * np.sqrt(3.0)
            V1 *= np.sign(np.linalg.det(V1))
            V2 = (M.T @ V1.reshape(9)).reshape(3, 3) / 3.0
            if lam is None:
                lam = np.sign(np.linalg.det(V2)) * s[0] / 3.0
            mats = [V1, V2 / lam]
        for (name, inverted), V in zip(key, mats, strict=True):
            if name not in R:
                Q = project_so3(V)
                R[name] = Q.T if inverted else Q
    return R


def _translation_rows(side, R, streams, n, index):
    """A side's translation as (coefficients (n, 3, 3k), constant (n, 3))."""
    k = len(index)
    A = np.zeros((n, 3, 3 * k))
    c = np.zeros((n, 3))
    prefix = np.broadcast_to(np.eye(3), (n, 3, 3))
    for f in side:
        if f.known:
            T = np.asarray(streams[f.name], dtype=float)
            Rf, tf = T[:, :3, :3], T[:, :3, 3]
            if f.inverted:
                Rf = Rf.swapaxes(-1, -2)
                tf = -np.einsum("nij,nj->ni", Rf, tf)
            c = c + np.einsum("nij,nj->ni", prefix, tf)
        else:
            Rf = R[f.name].T if f.inverted else R[f.name]
            j = index[f.name]
            A[:, :, 3 * j : 3 * j + 3] += -(prefix @ Rf) if f.inverted else prefix
        prefix = prefix @ Rf
    return A, c


def linear_closed_form(chain, streams):
    """X, Y, ... of a chain from its rotations' lifted null vector and a linear least squares.

    Parameters
    ----------
    chain : relax.chain.Chain
    streams : mapping of str to ndarray, shape (n, 4, 4)

    Returns
    -------
    Ts : ndarray, shape (k, 4, 4)
        The unknowns in :attr:`Chain.unknowns` order.
    info : dict
        ``singular_values`` (the least three), ``gap`` (the second least over the largest: how
        well the rotations are determined) and ``translation_rank``.

    Raises
    ------
    ValueError
        With more than two unknowns on a side.
    DegenerateMotionError
        Where the motions leave a rotation or translation undetermined.
    """
    n = len(streams[chain.measured])
    R, info = _rotation_solve(chain, streams, n)
    index = {u: j for j, u in enumerate(chain.unknowns)}
    Al, cl = _translation_rows(chain.left, R, streams, n, index)
    Ar, cr = _translation_rows(chain.right, R, streams, n, index)
    M, b = (Al - Ar).reshape(3 * n, -1), (cr - cl).reshape(-1)
    t, _, rank, _ = np.linalg.lstsq(M, b, rcond=None)
    if rank < M.shape[1]:
        raise DegenerateMotionError(
            f"The motions leave a translation of {', '.join(chain.unknowns)} undetermined in "
            f"{chain.equation!r} (rank {rank} of {M.shape[1]}); vary the rotations"
        )
    Ts = np.stack(
        [make_transform(R[u], t[3 * j : 3 * j + 3]) for j, u in enumerate(chain.unknowns)]
    )
    return Ts, {**info, "translation_rank": int(rank)}
