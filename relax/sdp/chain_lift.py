r"""The SE(3) lift of any chain: entries indexed by the chain's unknowns, not by X, Y, Z.

A side of a chain, :math:`K_0 U_1 K_1 \cdots`, with :math:`K_j` the products of its known
streams and at most two unknowns, has its top 3 x 4 block (rotation and translation) linear in

.. math::

    z = [h;\ r_{U};\ t_{U}/L\ \text{(every unknown U)};\ p_{U_1U_2}\ \text{(every side with two)}],
    \qquad p_{U_1U_2} = R_{U_1} \otimes [R_{U_2}\ t_{U_2}/L] \ (3\times3\times3\times4),

because with :math:`\tilde U = [T_U; 0\,0\,0\,h]` the side is
:math:`\sum K_0[a, r_1]\,\tilde U_1[r_1, c_1]\,K_1[c_1, r_2]\,\tilde U_2[r_2, c_2]\,K_2[c_2, y]`
and :math:`K_1`'s last row :math:`(0, 0, 0, 1)` leaves no product of :math:`t_{U_1}` with
:math:`U_2` (the derivation of :mod:`relax.sdp.se3_lift`, for every side). So the residual of
measurement i, the top block of :math:`\mathrm{left}_i - \mathrm{right}_i`, is :math:`M_i z`
and any weighted sum of squares of it is :math:`z^\top Q z`. For ``"A X B = Y C Z"`` this *is*
the 145-entry lift of :mod:`relax.sdp.se3_lift`, entry for entry (tested: the same Q and the
same constraint rows); ``"A X B = Y"`` and ``"A X = Y B"`` have 25 entries, ``"A X = X B"`` 13,
``"A X B Y = Z C W D"`` 265 (two product blocks, :math:`R_X \otimes T_Y` and
:math:`R_Z \otimes T_W`).

With ``translations=False`` the lift keeps the rotations alone (``r_U`` and
:math:`R_{U_1}\otimes R_{U_2}`): the rotation problem :math:`\sum_i \|R(\mathrm{left}_i) -
R(\mathrm{right}_i)\|_F^2` of the SDP initializer (:mod:`relax.sdp.chain_sdp`).

Constraint sets (``A_k``, :math:`\langle A_k, zz^\top\rangle = b_k`, row 0 :math:`h^2 = 1`),
families indexed by the unknowns and the product blocks:

``"default"``
    :math:`h^2 = 1`; per unknown the orthogonality of rows and columns and the handedness of
    the columns (20 rows, :func:`relax.sdp.se3_lift._rotation_rows`); per product block the
    linking :math:`h\,p_{abcd} = (R_{U_1})_{ab}(T_{U_2})_{cd}`
    (:func:`relax.sdp.se3_lift.product_linking`).
``"redundant"``
    the default rows and, per product block, commutation, the orthogonality of both rotations
    carried into the block and its quadratic forms
    (:func:`relax.sdp.se3_lift.product_redundant`).

Not served (a ``ValueError`` says which): an inverted unknown (:math:`U^{-1}` has the
translation :math:`-R_U^\top t_U`, quadratic in the lift), more than two unknowns on a side,
or one unknown twice on a side.
"""

from __future__ import annotations

from functools import cache, cached_property

import numpy as np

from ..so3 import hat
from .se3_lift import H, _Builder, _rotation_rows, product_linking, product_redundant

__all__ = ["ChainLift", "chain_lift", "SETS"]

SETS = ("default", "redundant")


def _known_product(factors, streams, n, translations):
    """The product of known factors per measurement, (n, 4, 4) or rotations (n, 3, 3)."""
    d = 4 if translations else 3
    K = np.broadcast_to(np.eye(d), (n, d, d))
    for f in factors:
        T = np.asarray(streams[f.name], dtype=float)
        if f.inverted:
            R = T[:, :3, :3].swapaxes(-1, -2)
            if translations:
                T = np.zeros_like(T)
                T[:, :3, :3] = R
                T[:, :3, 3] = -np.einsum("nij,nj->ni", R, streams[f.name][:, :3, 3])
                T[:, 3, 3] = 1.0
            else:
                T = R
        elif not translations:
            T = T[:, :3, :3]
        K = K @ T
    return K


class ChainLift:
    """The lift of one chain: index maps, lift vector, residual matrices, constraints.

    Parameters
    ----------
    chain : relax.chain.Chain
    translations : bool
        Lift the poses (True) or the rotations alone.

    Attributes
    ----------
    dim : int
        Entries of ``z``.
    rotation, translation : dict of str to int
        Offsets of :math:`\\mathrm{vec} R_U` (row-major) and :math:`t_U / L` per unknown.
    products : dict of (str, str) to int
        Offsets of the product blocks :math:`R_{U_1}\\otimes T_{U_2}`.
    """

    def __init__(self, chain, translations=True):
        self.chain, self.translations = chain, translations
        self.w = 4 if translations else 3  # columns of an unknown's block T_U
        self.sides = []
        for side in (chain.left, chain.right):
            inverted = [str(f) for f in side if not f.known and f.inverted]
            if inverted:
                raise ValueError(
                    f"Expected no inverted unknown for the SE(3) lift of {chain.equation!r}, got "
                    f"{', '.join(inverted)} (its translation is quadratic in the lift)"
                )
            us = [f.name for f in side if not f.known]
            if len(us) > 2 or len(set(us)) < len(us):
                raise ValueError(
                    f"Expected at most two different unknowns on each side of {chain.equation!r} "
                    f"for the lift, got {' '.join(us)}"
                )
            self.sides.append(side)
        off, self.rotation, self.translation = 1, {}, {}
        for u in chain.unknowns:
            self.rotation[u], off = off, off + 9
            if translations:
                self.translation[u], off = off, off + 3
        self.products = {}
        for side in self.sides:
            us = tuple(f.name for f in side if not f.known)
            if len(us) == 2 and us not in self.products:
                self.products[us], off = off, off + 27 * self.w
        self.dim = off
        self._gathers = {}

    # -- indices ---------------------------------------------------------------------------------

    def entry(self, u, c, d):
        """Index of entry (c, d) of :math:`T_U = [R_U\\ t_U/L]` (d < 3: the rotation)."""
        return self.rotation[u] + 3 * c + d if d < 3 else self.translation[u] + c

    def product(self, pair, a, b, c, d):
        """Index of :math:`(R_{U_1})_{ab} (T_{U_2})_{cd}` in the block of ``pair``."""
        return self.products[pair] + ((3 * a + b) * 3 + c) * self.w + d

    # -- values ----------------------------------------------------------------------------------

    def _block(self, T, L):
        return np.c_[T[:3, :3], T[:3, 3] / L] if self.translations else T[:3, :3]

    def vector(self, poses, L=1.0):
        """``z`` (dim,) of the unknowns ``poses`` (k, 4, 4) in the chain's order."""
        P = dict(zip(self.chain.unknowns, poses, strict=True))
        parts = [[1.0]]
        for u in self.chain.unknowns:
            parts.append(P[u][:3, :3].ravel())
            if self.translations:
                parts.append(P[u][:3, 3] / L)
        for u1, u2 in self.products:
            parts.append(np.einsum("ab,cd->abcd", P[u1][:3, :3], self._block(P[u2], L)).ravel())
        return np.concatenate(parts)

    def jacobian(self, poses, L=1.0):
        """``dz / dxi`` (dim, 6k) for right perturbations ``T exp(xi^)``, ``xi = (w, v)``."""
        k = len(self.chain.unknowns)
        J = np.zeros((self.dim, 6 * k))
        P = dict(zip(self.chain.unknowns, poses, strict=True))
        dT = {}
        for j, u in enumerate(self.chain.unknowns):
            R = P[u][:3, :3]
            for e in range(3):
                J[self.rotation[u] : self.rotation[u] + 9, 6 * j + e] = (
                    R @ hat(np.eye(3)[e])
                ).ravel()
                if self.translations:
                    J[self.translation[u] : self.translation[u] + 3, 6 * j + 3 + e] = R[:, e] / L
            dR = J[self.rotation[u] : self.rotation[u] + 9].reshape(3, 3, 6 * k)
            if self.translations:
                dt = J[self.translation[u] : self.translation[u] + 3].reshape(3, 1, 6 * k)
                dT[u] = (dR, np.concatenate([dR, dt], 1))
            else:
                dT[u] = (dR, dR)
        for (u1, u2), off in self.products.items():
            dp = np.einsum("abk,cd->abcdk", dT[u1][0], self._block(P[u2], L)) + np.einsum(
                "ab,cdk->abcdk", P[u1][:3, :3], dT[u2][1]
            )
            J[off : off + 27 * self.w] = dp.reshape(-1, 6 * k)
        return J

    def zmax(self, L, radius):
        """Largest |z_i| (dim,) over poses with translations within ``radius`` (m)."""
        out = np.ones(self.dim)
        r = radius / L
        for off in self.translation.values():
            out[off : off + 3] = r
        for off in self.products.values():
            block = out[off : off + 27 * self.w].reshape(27, self.w)
            if self.translations:
                block[:, 3] = r
        return out

    # -- residuals -------------------------------------------------------------------------------

    def _gather(self, us):
        """``(rows, cols, powers)``: the map from the entries of the side's :math:`\tilde U`
        products to z, cached per tuple of unknowns. It is injective where it is not zero, so
        a side's matrix is a gather of its coefficient columns, each times ``L ** power``
        (translations are stored divided by L)."""
        if us in self._gathers:
            return self._gathers[us]
        e = 4 if self.translations else 3

        def single(u, r, c):  # (index, power of L) of entry (r, c) of U~, or None (always 0)
            if r < 3:
                return self.entry(u, r, c), int(c == 3)
            return (H, 0) if c == 3 else None

        out = []
        if not us:
            out.append((0, H, 0))
        elif len(us) == 1:
            for r in range(e):
                for c in range(e):
                    s = single(us[0], r, c)
                    if s is not None:
                        out.append((r * e + c, *s))
        else:
            for r1 in range(e):
                for c1 in range(e):
                    for r2 in range(e):
                        for c2 in range(e):
                            row = ((r1 * e + c1) * e + r2) * e + c2
                            if r1 == 3:  # h (or 0) times U_2's entry
                                s = single(us[1], r2, c2) if c1 == 3 else None
                            elif c1 == 3:  # t_U1 times U_2's last row (h or 0); else K_1's 0
                                s = (self.entry(us[0], r1, 3), 1) if (r2, c2) == (3, 3) else None
                            elif r2 == 3:  # R_U1 times h (or 0)
                                s = (self.entry(us[0], r1, c1), 0) if c2 == 3 else None
                            else:  # the product block: added by slices in _side
                                s = None
                            if s is not None:
                                out.append((row, *s))
        rows, cols, powers = (
            np.array(x, int) for x in (zip(*out, strict=True) if out else [(), (), ()])
        )
        self._gathers[us] = (rows, cols, powers)
        return self._gathers[us]

    def _side(self, side, streams, n, L, out, sign):
        """Add ``sign`` times the side's top block as a linear map of z (metres) to ``out``
        (n, 3, w, dim)."""
        t = self.translations
        runs, cur, us = [], [], []
        for f in side:
            if f.known:
                cur.append(f)
            else:
                runs.append(cur)
                cur = []
                us.append(f.name)
        runs.append(cur)
        K = [_known_product(r, streams, n, t) for r in runs]
        w, e = self.w, 4 if t else 3
        if not us:
            C = K[0][:, :3, :w, None]
        elif len(us) == 1:
            C = (
                K[0][:, :3, None, :, None]
                * K[1][:, None, :, :w].transpose(0, 1, 3, 2)[:, :, :, None, :]
            )
        else:
            # Entry (r1, c1, r2, c2) of U1~ (x) U2~ has the coefficient K0[a, r1] K1[c1, r2]
            # K2[c2, y]; the product block (r1, c1, r2 < 3) is one slice of z, in its order.
            K2 = K[2][:, :, :w].swapaxes(1, 2)  # (n, y, c2)
            Kp = (K[0][:, :3, :3, None, None] * K[1][:, None, None, :3, :3]).reshape(n, 3, 27)
            Cp = (Kp[:, :, None, :, None] * K2[:, None, :, None, :]).reshape(n, 3, w, 27 * w)
            if t:
                Cp[..., 3::4] *= L  # the translation column of T_U2, stored divided by L
            off = self.products[tuple(us)]
            out[..., off : off + 27 * w] += sign * Cp
            rows, cols, powers = self._gather(tuple(us))
            r1, c1, r2, c2 = np.unravel_index(rows, (e,) * 4)
            C = np.einsum("naj,nj,nyj->nayj", K[0][:, :3][:, :, r1], K[1][:, c1, r2], K2[:, :, c2])
            out[..., cols] += (sign * L**powers) * C
            return
        C = C.reshape(n, 3, w, -1)
        rows, cols, powers = self._gather(tuple(us))
        out[..., cols] += (sign * L**powers) * np.take(C, rows, axis=-1)

    def residual_matrices(self, streams, L=1.0):
        """``M`` (n, 3w, dim): :math:`M_i z` = the top block of left - right, rotation entries
        (row-major) first, then the translation (metres)."""
        n = len(streams[self.chain.measured])
        D = np.zeros((n, 3, self.w, self.dim))
        self._side(self.sides[0], streams, n, L, D, 1.0)
        self._side(self.sides[1], streams, n, L, D, -1.0)
        rot = D[:, :, :3].reshape(n, 9, self.dim)
        if not self.translations:
            return rot
        return np.concatenate([rot, D[:, :, 3]], axis=1)

    # -- constraints -----------------------------------------------------------------------------

    def constraints(self, name="redundant"):
        """Constraint set ``name`` (module docstring) as sparse (k, dim * dim); row 0 h^2 = 1."""
        if name not in SETS:
            raise ValueError(f"Expected `constraints` in {SETS}, got {name!r}")
        return self._constraints[name]

    @cached_property
    def _constraints(self):
        out = {}
        for name in SETS:
            b = _Builder(self.dim)
            b.add([(1.0, H, H)])
            for u in self.chain.unknowns:
                _rotation_rows(b, self.rotation[u])
            for pair in self.products:
                product_linking(b, *self._product_args(pair), self.w)
            if name == "redundant":
                for pair in self.products:
                    r1, tz, p = self._product_args(pair)
                    product_redundant(b, r1, self.rotation[pair[1]], tz, p, self.w)
            out[name] = b.matrix()
        return out

    def _product_args(self, pair):
        u1, u2 = pair
        return (
            self.rotation[u1],
            lambda c, d: self.entry(u2, c, d),
            lambda a, b, c, d: self.product(pair, a, b, c, d),
        )

    def rounded(self, v, L=1.0):
        """Poses (k, 4, 4) from a lift vector ``v`` (dim,) scaled to ``v[0] = 1``: each rotation
        block projected onto SO(3), translations times ``L`` (zero without them)."""
        from ..so3 import project_so3

        v = v / v[0]
        out = np.tile(np.eye(4), (len(self.chain.unknowns), 1, 1))
        for j, u in enumerate(self.chain.unknowns):
            out[j, :3, :3] = project_so3(v[self.rotation[u] : self.rotation[u] + 9].reshape(3, 3))
            if self.translations:
                out[j, :3, 3] = v[self.translation[u] : self.translation[u] + 3] * L
        return out


@cache
def chain_lift(chain, translations=True) -> ChainLift:
    """The :class:`ChainLift` of ``chain`` (a :class:`relax.chain.Chain`), built once per chain:
    its constraint sets take 0.2-0.5 s to build for two product blocks."""
    return ChainLift(chain, translations)
