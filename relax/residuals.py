r"""Residuals of :math:`A X B = Y C Z` and their Jacobians in the right perturbation.

Jacobians are with respect to :math:`(\delta_X, \delta_Y, \delta_Z) \in \mathbb R^{18}`
where :math:`X \mapsto X\exp(\delta_X^\wedge)` and likewise for Y and Z
(each block ``(omega, v)``, rotation first).
"""

from __future__ import annotations

import weakref
from collections import OrderedDict

import numpy as np

from .chain.kernel import ChainKernel
from .chain.model import DEFAULT_CHAIN, Chain
from .se3 import inverse_transform

_DEFAULT = Chain.parse(DEFAULT_CHAIN)

__all__ = ["predict_B", "tangent_residuals", "frobenius_residuals", "GENERATORS"]


def _generators():
    G = np.zeros((6, 4, 4))
    for k, (i, j) in enumerate(((2, 1), (0, 2), (1, 0))):
        G[k, i, j], G[k, j, i] = 1.0, -1.0
    for k in range(3):
        G[3 + k, k, 3] = 1.0
    return G


#: se(3) generators in the (omega, v) order, shape (6, 4, 4).
GENERATORS = _generators()


def predict_B(A, C, X, Y, Z):
    """Predicted tracker measurements ``(A X)^-1 Y C Z``, shape (n, 4, 4)."""
    return inverse_transform(A @ X) @ (Y @ C @ Z)


def tangent_residuals(A, B, C, X, Y, Z, jacobian=True):
    r"""Residuals :math:`r_i = \log(B_i^{-1}\hat B_i)^\vee` (n, 6) and Jacobians (n, 6, 18).

    With :math:`\hat B = (AX)^{-1} Y C Z` and :math:`E = B^{-1}\hat B`:
    :math:`\partial r/\partial\delta_X = -J_r^{-1}(r)\,\mathrm{Ad}_{\hat B^{-1}}`,
    :math:`\partial r/\partial\delta_Y = J_r^{-1}(r)\,\mathrm{Ad}_{(CZ)^{-1}}`,
    :math:`\partial r/\partial\delta_Z = J_r^{-1}(r)`.

    Returns
    -------
    r : ndarray, shape (n, 6)
    J : ndarray, shape (n, 6, 18), or None when not ``jacobian``
    B_pred : ndarray, shape (n, 4, 4)
        :math:`\hat B`.
    """
    return _tangent_residuals(_TangentData(A, B, C), X, Y, Z, jacobian)


def _TangentData(A, B, C):
    """What the residuals need of A, B, C, formed once per data set: the kernel of the chain
    ``"A X B = Y C Z"`` (:class:`relax.chain.ChainKernel`, the one kernel of every chain).

    For read-only arrays (a :class:`~relax.data.CalibrationData`'s) the kernel is formed once and
    shared (:data:`_KERNELS`, by identity): ``calibrate()`` evaluates the same data in its
    initializer check, the refiner and its diagnostics.
    """
    arrays = (A, B, C)
    if not all(isinstance(T, np.ndarray) and not T.flags.writeable for T in arrays):
        return ChainKernel(_DEFAULT, {"A": A, "B": B, "C": C})
    for stale in [k for k, (refs, _) in _KERNELS.items() if any(ref() is None for ref in refs)]:
        del _KERNELS[stale]  # a data set freed: its kernel goes too
    key = tuple(id(T) for T in arrays)
    entry = _KERNELS.get(key)
    if entry is not None and all(ref() is T for ref, T in zip(entry[0], arrays)):
        _KERNELS.move_to_end(key)
        return entry[1]
    kernel = ChainKernel(_DEFAULT, {"A": A, "B": B, "C": C})
    kernel.memo = OrderedDict()
    _KERNELS[key] = (tuple(weakref.ref(T) for T in arrays), kernel)
    while len(_KERNELS) > _KEPT:
        _KERNELS.popitem(last=False)
    return kernel


#: Kernels of read-only data arrays, by the arrays' identity (checked by weak references, so an id
#: reused after its array is freed is not mistaken for it); the last _KEPT data sets still alive.
_KERNELS: OrderedDict = OrderedDict()
_KEPT = 4
#: Evaluations kept per shared kernel (by the exact bytes of X, Y, Z): the diagnostics' estimates
#: are the refiner's first and last iterates. At most _MEMO_BYTES of them (J is 864 n bytes: at
#: n = 10^4 three are kept; far larger data sets are evaluated again).
_EVALUATIONS = 4
_MEMO_BYTES = 32 * 2**20


def _tangent_residuals(data, X, Y, Z, jacobian=True):
    """:func:`tangent_residuals` from a :func:`_TangentData`.

    On a shared kernel the result is kept and returned read-only (the same arrays to every
    caller at the same X, Y, Z: bit-identical to evaluating again).
    """
    memo = getattr(data, "memo", None)
    if memo is None:
        return data.evaluate((X, Y, Z), jacobian)
    key = b"".join(np.ascontiguousarray(T, dtype=float).tobytes() for T in (X, Y, Z))
    out = memo.get(key)
    if out is not None and (out[1] is not None or not jacobian):
        memo.move_to_end(key)
        return out
    out = data.evaluate((X, Y, Z), jacobian)
    if _nbytes(out) > _MEMO_BYTES:
        return out
    for a in out:
        if a is not None:
            a.setflags(write=False)
    memo[key] = out
    while len(memo) > _EVALUATIONS or sum(_nbytes(v) for v in memo.values()) > _MEMO_BYTES:
        memo.popitem(last=False)
    return out


def _nbytes(out):
    return sum(a.nbytes for a in out if a is not None)


def frobenius_residuals(A, B, C, X, Y, Z, length_scale=1.0, rotation_only=False):
    """Entries of ``A X B - Y C Z`` (top 3x4, translation column divided by ``length_scale``).

    Returns
    -------
    r : ndarray, shape (n, k)
        ``k = 12``, or ``9`` when ``rotation_only`` (the rotation block alone).
    J : ndarray, shape (n, k, 18)
    """
    AX = A @ X
    CZ = C @ Z
    L, Rr = AX @ B, Y @ CZ
    cols = 3 if rotation_only else 4
    w = np.ones((3, cols))
    if not rotation_only:
        w[:, 3] = 1.0 / length_scale
    r = ((L - Rr)[:, :3, :cols] * w).reshape(len(A), -1)
    dX = (AX[:, None] @ GENERATORS) @ B[:, None]
    dY = -((Y @ GENERATORS)[None] @ CZ[:, None])
    dZ = -(Rr[:, None] @ GENERATORS)
    J = np.concatenate([dX, dY, dZ], axis=1)[:, :, :3, :cols] * w  # (n, 18, 3, cols)
    return r, J.reshape(len(A), 18, -1).transpose(0, 2, 1)
