r"""A closed chain as an equation of transforms: which factors are measured, which are unknown.

A chain is two products of 4x4 factors that close, ``"A X B = Y C Z"``: each factor is a known
*stream* (one transform per measurement, named by the data set) or an *unknown* (one transform
for all measurements), optionally inverted (``"X^-1"``). The residual of measurement *i* lives at
one chosen *measured* stream S (where the noise is): the chain is solved for S,
:math:`\hat S_i = F_1 F_2 \cdots F_m` (each :math:`F` a factor or an inverse), and

.. math::

    r_i = \log\big(S_i^{-1}\hat S_i\big)^\vee \in \mathbb R^6, \quad (\omega, v).

For ``"A X B = Y C Z"`` with S = B this is today's :math:`\hat B = X^{-1}A^{-1} Y C Z`.

The table of the chains in this field (``docs/chains.md`` has OpenCV's arguments mapped):

=====================  ==========================================================
``"A X = X B"``        hand-eye from motion pairs (Tsai–Lenz, Park–Martin, ...)
``"A X B = Y"``        robot-world hand-eye, every pose (eye-in-hand: A base->flange)
``"A X = Y B"``        robot-world hand-eye as Zhuang, Shah, Li write it
``"A X B = Y C Z"``    dual-robot (Wang, Ma, Qin; this toolkit's first chain)
``"A X B Y = Z C W D"``  two robots and two sensors (Wu et al.; LibC3P's AXBY = ZCWD)
=====================  ==========================================================
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["Chain", "Factor", "DEFAULT_CHAIN", "UNKNOWN_LETTERS"]

#: The chain every command assumes unless told otherwise.
DEFAULT_CHAIN = "A X B = Y C Z"
#: Without a data set to name the streams, these letters are the unknowns (the field's usage).
UNKNOWN_LETTERS = frozenset("WXYZ")

_TOKEN = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)(\^-1|\^\{-1\}|⁻¹)?$")


@dataclass(frozen=True)
class Factor:
    """One factor of a product: ``name``, inverted or not, known (a stream) or unknown."""

    name: str
    inverted: bool
    known: bool

    def inverse(self) -> Factor:
        return Factor(self.name, not self.inverted, self.known)

    def __str__(self):
        return self.name + ("^-1" if self.inverted else "")


def _invert(product):
    return tuple(f.inverse() for f in reversed(product))


def _tokens(side, equation):
    side = side.strip()
    if not side:
        raise ValueError(f"Expected `chain` to have factors on both sides of '=', got {equation!r}")
    # "AXB" (no spaces) is read letter by letter; "A X^-1 B" or "A1 X B1" by whitespace.
    parts = side.split() if (" " in side or "^" in side or "⁻" in side) else list(side)
    out = []
    for p in parts:
        m = _TOKEN.match(p)
        if m is None:
            raise ValueError(
                f"Expected `chain` factors like 'A', 'X' or 'X^-1', got {p!r} in {equation!r}"
            )
        out.append((m.group(1), m.group(2) is not None))
    return out


@dataclass(frozen=True)
class Chain:
    r"""A closed chain ``left = right`` of known streams and unknown transforms.

    Build one with :meth:`parse`. Attributes
    ----------
    equation : str
        As written, normalised (``"A X B = Y C Z"``).
    left, right : tuple of Factor
    unknowns : tuple of str
        In order of first appearance: the order of the parameters (6 each, rotation first)
        and of ``Estimate``-like results.
    streams : tuple of str
        The known streams, in order of appearance.
    measured : str
        The stream the residual lives at.
    predicted : tuple of Factor
        :math:`\hat S = F_1\cdots F_m`, the chain solved for the measured stream.
    """

    equation: str
    left: tuple
    right: tuple
    unknowns: tuple
    streams: tuple
    measured: str
    predicted: tuple

    @classmethod
    def parse(cls, equation, streams=None, measured=None) -> Chain:
        """A chain from its equation.

        Parameters
        ----------
        equation : str or Chain
            ``"A X B = Y C Z"``, ``"AXB=YCZ"``, ``"A X = X B"``, ``"A X^-1 = Y B"``...
        streams : iterable of str, optional
            The data set's stream names: factors named so are known, the others unknown.
            Default: the letters W, X, Y, Z are unknown, all others known.
        measured : str, optional
            The stream the residual lives at; default ``"B"`` where it is a stream of the chain,
            else the last stream of the right side (else of the left).

        Raises
        ------
        ValueError
            Naming the problem: no '=' or several, a stream that appears twice or inverted
            on both sides, no unknown, a measured stream not in the chain or not once in it.
        """
        if isinstance(equation, Chain):
            if streams is None and measured in (None, equation.measured):
                return equation
            equation = equation.equation
        if not isinstance(equation, str):
            raise ValueError(
                f"Expected `chain` to be an equation such as 'A X B = Y C Z', got "
                f"{type(equation).__name__}"
            )
        sides = equation.split("=")
        if len(sides) != 2:
            raise ValueError(f"Expected `chain` to have one '=', got {equation!r}")
        known = (
            (lambda name: name not in UNKNOWN_LETTERS)
            if streams is None
            else set(streams).__contains__
        )
        left, right = (
            tuple(Factor(n, inv, known(n)) for n, inv in _tokens(s, equation)) for s in sides
        )
        everything = left + right
        unknowns = tuple(dict.fromkeys(f.name for f in everything if not f.known))
        names = tuple(dict.fromkeys(f.name for f in everything if f.known))
        if not unknowns:
            raise ValueError(f"Expected `chain` to have an unknown transform, got {equation!r}")
        if not names:
            raise ValueError(f"Expected `chain` to have a measured stream, got {equation!r}")
        counts = {n: sum(f.name == n for f in everything) for n in names}
        if measured is None:
            measured = (
                "B"
                if "B" in names
                else next((f.name for f in reversed(right) if f.known), names[-1])
            )
        if measured not in names:
            raise ValueError(
                f"Expected `measured` to be a stream of {equation!r} ({', '.join(names)}), "
                f"got {measured!r}"
            )
        if counts[measured] != 1:
            raise ValueError(
                f"Expected the measured stream {measured!r} once in {equation!r}, got "
                f"{counts[measured]} times"
            )
        normal = " ".join(map(str, left)) + " = " + " ".join(map(str, right))
        return cls(
            normal, left, right, unknowns, names, measured, _solve_for(left, right, measured)
        )

    # -- what the engine reads --------------------------------------------------------------------

    @property
    def n_params(self) -> int:
        """Parameters: 6 per unknown."""
        return 6 * len(self.unknowns)

    def index(self, unknown) -> slice:
        """The parameters of ``unknown`` (a slice of 6)."""
        k = self.unknowns.index(unknown)
        return slice(6 * k, 6 * k + 6)

    @property
    def is_default(self) -> bool:
        """Whether this is ``"A X B = Y C Z"`` with B measured (the dual-robot chain)."""
        return self.equation == DEFAULT_CHAIN and self.measured == "B"

    def __str__(self):
        return self.equation


def _solve_for(left, right, measured):
    """The chain solved for the measured stream: :math:`\\hat S` as a product of factors."""
    if any(f.name == measured for f in right):
        left, right = right, left
    k = next(i for i, f in enumerate(left) if f.name == measured)
    # P S Q = R  ->  S = P^-1 R Q^-1 (and S^-1 = ... inverted)
    expr = _invert(left[:k]) + right + _invert(left[k + 1 :])
    return _invert(expr) if left[k].inverted else expr
