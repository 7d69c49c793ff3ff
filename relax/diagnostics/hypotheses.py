r"""What may be wrong with a data file, as hypotheses: the mistake and how to undo it.

A :class:`Hypothesis` names the mistakes a file as written may hold, each undone by
:func:`apply_hypothesis` in this order, all in terms of the file's own streams A, B, C:

1. one stream paired ``lag`` rows late: its row ``i + lag`` belongs with the others' row ``i``
   (``|lag|`` rows are dropped);
2. B's translations at the wrong scale (millimetres, a wrong marker size): multiplied by
   ``scale``;
3. streams holding the inverse transform (the other frame convention): inverted;
4. the robots' roles exchanged: A and C swapped (their held-still groups too).

One exact symmetry ties these together. Since :math:`A X B = Y C Z` is equivalent to
:math:`C Z B^{-1} = Y^{-1} A X`, the data :math:`(C, B^{-1}, A)` fit exactly as well as
:math:`(A, B, C)`, with :math:`(X, Y, Z)` relabelled :math:`(Z, Y^{-1}, X)`. So a hypothesis and
its :meth:`Hypothesis.partner` (robots exchanged once more and B inverted once more) explain the
data equally well geometrically, and only the noise model tells them apart: the true convention
leaves B's residuals without the lever-arm inflation that inverting a noisy B puts into their
translation. They are one *class* (:meth:`Hypothesis.class_key`).
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, fields, replace

import numpy as np

from ..data import HELD_STILL, CalibrationData
from ..se3 import inverse_transform

__all__ = [
    "Hypothesis",
    "apply_hypothesis",
    "conventions",
    "partner_estimate",
    "scale_words",
    "stream_inverses",
]

#: Scales named in words: the factor, what it means.
_NAMED_SCALES = (
    (1e-3, "millimetres to metres"),
    (1e3, "1000 times too small: metres written as kilometres, or millimetres read twice?"),
    (1e-2, "centimetres to metres?"),
    (1e2, "100 times too small: a marker size in centimetres?"),
)
#: A scale within this relative distance of a named one is called by its name.
_NAMED_TOL = 0.02


def scale_words(s) -> str:
    """``"B's translations x0.001 (millimetres to metres)"`` and the like for a factor ``s``."""
    for f, what in _NAMED_SCALES:
        if abs(s / f - 1.0) <= _NAMED_TOL:
            return f"B's translations x{s:.4g} ({what})"
    return f"B's translations x{s:.4g} (a wrong marker size?)"


@dataclass(frozen=True)
class Hypothesis:
    """The mistakes a file may hold (see the module's docstring); all off: the file as given.

    Attributes
    ----------
    swap : bool
        The robots' roles exchanged: A and C swapped.
    inverted : str
        Streams of the file (some of ``"ABC"``) holding the inverse transform.
    lag_stream : str
        ``""`` or the stream (``"A"``, ``"B"``, ``"C"``) paired ``lag`` rows late.
    lag : int
        Its row ``i + lag`` belongs with the other streams' row ``i``.
    scale : float
        Factor on B's translations.
    """

    swap: bool = False
    inverted: str = ""
    lag_stream: str = ""
    lag: int = 0
    scale: float = 1.0

    def __post_init__(self):
        inv = "".join(sorted(set(self.inverted)))
        if set(inv) - set("ABC") or len(inv) != len(self.inverted):
            raise ValueError(
                f"Expected `inverted` to name distinct streams of A, B, C, got {self.inverted!r}"
            )
        object.__setattr__(self, "inverted", inv)
        if (self.lag_stream == "") != (self.lag == 0) or self.lag_stream not in ("", "A", "B", "C"):
            raise ValueError(
                f"Expected `lag_stream` in A, B, C with a nonzero `lag` (or neither), got "
                f"{self.lag_stream!r} and {self.lag}"
            )
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"Expected `scale` to be positive, got {self.scale}")

    @property
    def is_given(self) -> bool:
        """Whether it changes nothing."""
        return not self.changes

    @property
    def changes(self) -> int:
        """How many mistakes it names."""
        return int(self.swap) + len(self.inverted) + int(self.lag != 0) + int(self.scale != 1.0)

    def partner(self) -> Hypothesis:
        """The hypothesis that fits the data exactly as well (robots and B's inversion flipped)."""
        inv = "".join(sorted(set(self.inverted) ^ {"B"}))
        return replace(self, swap=not self.swap, inverted=inv)

    def class_key(self) -> tuple:
        """The same for a hypothesis and its partner (and for any scale but 1 alike)."""
        conv = frozenset({(self.swap, self.inverted), (not self.swap, self.partner().inverted)})
        return conv, self.lag_stream, self.lag, self.scale != 1.0

    def words(self) -> list[str]:
        """What it changes, one phrase per mistake, in the order they are undone."""
        out = []
        if self.lag:
            k = abs(self.lag)
            rows = f"{k} row{'s' if k > 1 else ''}"
            late = "late" if self.lag > 0 else "early"
            out.append(f"{self.lag_stream} paired {rows} {late} (re-paired, {rows} dropped)")
        if self.scale != 1.0:
            out.append(scale_words(self.scale))
        if self.inverted:
            streams = " and ".join(self.inverted)
            out.append(f"{streams} inverted (the file held the inverse transforms)")
        if self.swap:
            out.append("robots 1 and 2 exchanged (A <-> C)")
        return out

    def label(self) -> str:
        """A short name: ``"as given"`` or the words joined by ``"; "``."""
        return "; ".join(self.words()) or "as given"

    def to_dict(self) -> dict:
        return {
            "swap": self.swap,
            "inverted": self.inverted,
            "lag_stream": self.lag_stream,
            "lag": self.lag,
            "scale": self.scale,
            "label": self.label(),
        }


def conventions():
    """The eight hypotheses of the file's own row pairing and scale with ``swap`` False.

    With their partners they are all sixteen combinations of inversions and the robots'
    exchange; one per class.
    """
    subsets = ["", "A", "B", "C", "AB", "AC", "BC", "ABC"]
    return [Hypothesis(inverted=s) for s in subsets]


def _lagged(A, B, C, stream, k):
    """Re-pair ``stream`` so that its row ``i + k`` meets the others' row ``i``."""
    n = A.shape[0]
    streams = {"A": A, "B": B, "C": C}
    if k == 0:
        return A, B, C
    mine, rest = (slice(k, n), slice(0, n - k)) if k > 0 else (slice(0, n + k), slice(-k, n))
    return tuple(streams[m][mine if m == stream else rest] for m in "ABC")


def _fixed(h, A, B, C, inv=None):
    """Scale, inversions and the robots' exchange of ``h`` on one set of (A, B, C).

    ``inv``: the inverses of (A, B, C) when known (the same rows), used where the stream is not
    rescaled.
    """
    if h.scale != 1.0:
        B = np.array(B)
        B[:, :3, 3] *= h.scale
        inv = None if inv is None else (inv[0], None, inv[2])
    out = []
    for k, (m, T) in enumerate(zip("ABC", (A, B, C))):
        if m in h.inverted:
            T = inv[k] if inv is not None and inv[k] is not None else inverse_transform(T)
        out.append(T)
    A, B, C = out
    return (C, B, A) if h.swap else (A, B, C)


def stream_inverses(data) -> dict:
    """The inverses of every stream of ``data``, ``{(suffix, stream): (m, 4, 4)}`` (suffix ``""``
    for the joint rows, else the held-still group's), computed once for the hypotheses that share
    them (:func:`apply_hypothesis`'s ``inverses``)."""
    out = {("", m): inverse_transform(getattr(data, m)) for m in "ABC"}
    for sfx, _ in HELD_STILL.values():
        if getattr(data, f"A_{sfx}") is not None:
            out.update({(sfx, m): inverse_transform(getattr(data, f"{m}_{sfx}")) for m in "ABC"})
    return out


def _unchecked(**kw) -> CalibrationData:
    """A data set of arrays taken from a validated one (sliced, inverted, rescaled): built
    without :class:`CalibrationData`'s validation and copies, the arrays made read-only."""
    d = object.__new__(CalibrationData)
    for f in fields(CalibrationData):
        if f.name in kw:
            v = kw[f.name]
        else:
            v = f.default if f.default is not MISSING else f.default_factory()
        if isinstance(v, np.ndarray) and v.flags.writeable:
            v = v.view()
            v.setflags(write=False)
        object.__setattr__(d, f.name, v)
    return d


def apply_hypothesis(data, h, *, inverses=None, check=True) -> CalibrationData:
    """``data`` with the mistakes ``h`` names undone (a new data set; ``data`` is unchanged).

    Held-still groups get the same scale, inversions and exchange (with the robots exchanged,
    the A-fixed group becomes the C-fixed one and back); a lag concerns the joint rows only.

    Parameters
    ----------
    data : CalibrationData
    h : Hypothesis
    inverses : dict, optional
        :func:`stream_inverses` of ``data``, reused instead of inverting again (a screen of many
        hypotheses on one file).
    check : bool
        Validate the new data set as :class:`CalibrationData` does. False skips it (and the
        copies): the transforms are ``data``'s own, validated already, sliced, inverted or
        rescaled.
    """
    if not isinstance(h, Hypothesis):
        raise ValueError(f"Expected `h` to be a Hypothesis, got {type(h).__name__}")
    if abs(h.lag) >= data.n - 2:
        raise ValueError(f"Expected `lag` below {data.n - 2} for {data.n} rows, got {h.lag}")
    inv = None
    if inverses is not None:
        inv = _lagged(*(inverses[("", m)] for m in "ABC"), h.lag_stream, h.lag)
    joint = _fixed(h, *_lagged(data.A, data.B, data.C, h.lag_stream, h.lag), inv)
    kw = {}
    for kind, (sfx, _) in HELD_STILL.items():
        if not data.has_held_still(kind):
            continue
        new = {"A": "C", "C": "A"}.get(kind, kind) if h.swap else kind
        nsfx = HELD_STILL[new][0]
        inv = None if inverses is None else tuple(inverses[(sfx, m)] for m in "ABC")
        parts = _fixed(h, *(getattr(data, f"{m}_{sfx}") for m in "ABC"), inv)
        kw.update({f"{m}_{nsfx}": T for m, T in zip("ABC", parts)})
        kw[f"{nsfx}_group"] = getattr(data, f"{sfx}_group")
    build = CalibrationData if check else _unchecked
    kw.update(zip("ABC", joint))
    return build(name=data.name, metadata=dict(data.metadata), **kw)


def partner_estimate(Ts):
    """X, Y, Z of the partner hypothesis from those of a hypothesis: ``(Z, Y^-1, X)``."""
    X, Y, Z = Ts
    return Z, inverse_transform(Y), X
