"""The calibration data set: joint measurements and optional held-still groups.

Three kinds of held-still group are known, each named by the measurement that
stays constant while the other two vary:

- ``"A"``: ``A_he, B_he, C_he, he_group``, the hand-eye group, recorded with
  the navigation robot held still (the paper's Z0 step; Ma et al.'s "A fixed");
- ``"C"``: ``A_fc, B_fc, C_fc, fc_group``, the operation robot held still;
- ``"B"``: ``A_fb, B_fb, C_fb, fb_group``, the tool held still in the tracker.

Each group array ``*_group`` numbers the still poses (several may be recorded,
as in the NAO data); the held-still transform is measured in every row, so it
may jitter slightly from row to row.

Where the held-still rows are *paired* (each row's A, B, C recorded together on one
closed chain, :attr:`CalibrationData.held_still_paired`, the default), they satisfy
:math:`A_i X B_i = Y C_i Z` like the joint rows: :meth:`CalibrationData.measurements`
stacks every such row, and the ML refiner, the Fisher information (CRB, Laplace), the
posterior's likelihood and the identifiability check use them all.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace

import numpy as np

from .validation import check_transforms

__all__ = ["CalibrationData", "HELD_STILL"]

#: Held-still kinds: the constant measurement -> (field prefix suffix, CSV label).
HELD_STILL = {"A": ("he", "hand_eye"), "C": ("fc", "fixed_C"), "B": ("fb", "fixed_B")}


@dataclass(frozen=True, eq=False)
class CalibrationData:
    r"""Measurements of :math:`A_i X B_i = Y C_i Z`.

    Parameters
    ----------
    A, B, C : array_like, shape (n, 4, 4)
        Joint measurements (both robots moving): navigation robot base to
        flange, tracker to tool, operation robot base to flange. Metres.
    A_he, B_he, C_he : array_like, shape (m, 4, 4), optional
        The hand-eye group, recorded with the navigation robot held still
        (the paper's Z0 step, section 2.2.1).
    he_group : array_like of int, shape (m,), optional
        Which still pose of the navigation robot each hand-eye measurement
        belongs to (several groups may be recorded, as in the NAO data);
        default: one group.
    name : str
        A label for reports.
    metadata : dict
        Free-form provenance.
    A_fc, B_fc, C_fc : array_like, shape (m_c, 4, 4), optional
        The "C fixed" group: the operation robot held still (C constant), the
        navigation robot and the tracker's tool moving (Ma et al. 2018).
    fc_group : array_like of int, shape (m_c,), optional
        Still pose of the operation robot per row; default: one group.
    A_fb, B_fb, C_fb : array_like, shape (m_b, 4, 4), optional
        The "B fixed" group: the tool held still relative to the tracker
        (B constant), both robots moving (Ma et al. 2018, Prob2).
    fb_group : array_like of int, shape (m_b,), optional
        Still pose per row; default: one group.
    held_still_paired : bool
        Whether the held-still rows are paired triples as recorded (row i's A, B and C
        measured together, so each satisfies :math:`A_i X B_i = Y C_i Z`): the default, and
        what a CSV row or ``axbycz convert`` gives. Then they are measurements beside the
        joint rows (:meth:`measurements`); set False where only each stream's distribution
        within a group is meaningful (streams recorded separately, rows not matched), as the
        correspondence-free initializers assume.

    Notes
    -----
    All arrays are validated (see :func:`relax.validation.check_transforms`)
    and stored as read-only float64 copies, so nothing the caller passed is
    modified afterwards.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    A_he: np.ndarray | None = None
    B_he: np.ndarray | None = None
    C_he: np.ndarray | None = None
    he_group: np.ndarray | None = None
    name: str = ""
    metadata: dict = field(default_factory=dict)
    A_fc: np.ndarray | None = None
    B_fc: np.ndarray | None = None
    C_fc: np.ndarray | None = None
    fc_group: np.ndarray | None = None
    A_fb: np.ndarray | None = None
    B_fb: np.ndarray | None = None
    C_fb: np.ndarray | None = None
    fb_group: np.ndarray | None = None
    held_still_paired: bool = True

    def __post_init__(self):
        A = check_transforms(self.A, "A")
        n = A.shape[0]
        B = check_transforms(self.B, "B", n=n)
        C = check_transforms(self.C, "C", n=n)
        for key, val in (("A", A), ("B", B), ("C", C)):
            object.__setattr__(self, key, _frozen(val))
        for kind, (sfx, _) in HELD_STILL.items():
            self._check_group(sfx, "a hand-eye group" if kind == "A" else f"a {kind}-fixed group")
        if not isinstance(self.held_still_paired, (bool, np.bool_)):
            raise ValueError(
                f"Expected `held_still_paired` to be a bool, got {self.held_still_paired!r}"
            )
        object.__setattr__(self, "held_still_paired", bool(self.held_still_paired))

    def _check_group(self, sfx, what):
        keys = (f"A_{sfx}", f"B_{sfx}", f"C_{sfx}")
        gkey = f"{sfx}_group"
        arrays = [getattr(self, k) for k in keys]
        if any(v is not None for v in arrays):
            if any(v is None for v in arrays):
                raise ValueError(
                    f"Expected all of `{keys[0]}`, `{keys[1]}`, `{keys[2]}` for {what}, "
                    f"got only some"
                )
            first = check_transforms(arrays[0], keys[0])
            m = first.shape[0]
            checked = [first] + [check_transforms(v, k, n=m) for k, v in zip(keys[1:], arrays[1:])]
            g = getattr(self, gkey)
            g = np.zeros(m, dtype=int) if g is None else np.asarray(g)
            if g.shape != (m,) or not np.issubdtype(g.dtype, np.integer):
                raise ValueError(
                    f"Expected `{gkey}` to be integers of shape ({m},), got {g.dtype} {g.shape}"
                )
            if m and g.min() < 0:
                raise ValueError(f"Expected `{gkey}` to be non-negative, got {int(g.min())}")
            for key, val in zip(keys + (gkey,), checked + [g.astype(int)]):
                object.__setattr__(self, key, _frozen(val))
        elif getattr(self, gkey) is not None:
            raise ValueError(f"Got `{gkey}` without {what} (`{keys[0]}`, `{keys[1]}`, `{keys[2]}`)")

    @property
    def n(self) -> int:
        """Number of joint measurements."""
        return self.A.shape[0]

    @property
    def has_hand_eye(self) -> bool:
        """Whether the A-fixed (hand-eye) group is present."""
        return self.A_he is not None

    @property
    def has_fixed_C(self) -> bool:
        """Whether the C-fixed group (operation robot held still) is present."""
        return self.A_fc is not None

    @property
    def has_fixed_B(self) -> bool:
        """Whether the B-fixed group (tool held still in the tracker) is present."""
        return self.A_fb is not None

    def has_held_still(self, kind) -> bool:
        """Whether the held-still group of ``kind`` (``"A"``, ``"B"`` or ``"C"``) is present."""
        return getattr(self, f"A_{_suffix(kind)}") is not None

    def held_still(self, kind) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        """The still poses of one kind of held-still group.

        Parameters
        ----------
        kind : {"A", "B", "C"}
            Which measurement is held constant (``"A"``: the hand-eye group).

        Returns
        -------
        list of (int, ndarray, ndarray, ndarray)
            ``(group id, A, B, C)`` per still pose, ids ascending, arrays of
            shape (m_k, 4, 4); empty when the data set has no such group.
        """
        sfx = _suffix(kind)
        A = getattr(self, f"A_{sfx}")
        if A is None:
            return []
        B, C, g = (
            getattr(self, f"B_{sfx}"),
            getattr(self, f"C_{sfx}"),
            getattr(self, f"{sfx}_group"),
        )
        return [(int(k), A[g == k], B[g == k], C[g == k]) for k in np.unique(g)]

    def measurements(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""Every row that measures :math:`A X B = Y C Z`: the joint rows, then the paired
        held-still rows.

        Held-still rows enter when :attr:`held_still_paired`, kinds in the order of
        :data:`HELD_STILL` (A, C, B), each in its stored order. Where any held-still row is a
        copy of a joint row (bit for bit), the joint rows are taken to be the held-still rows
        recorded again (the NAO data's 298 joint rows are its held-still rows) and the joint
        rows alone are returned: nothing is counted twice, and a :meth:`subset` or
        :meth:`split` of such a data set, which keeps the groups whole, does not bring the
        held-out rows back.

        Returns
        -------
        A, B, C : ndarray, shape (N, 4, 4)
            ``N = n`` without paired held-still rows (then the joint arrays themselves).
        """
        extra = self._extra_rows()
        if extra is None:
            return self.A, self.B, self.C
        if "_rows" not in self.__dict__:  # read-only, formed once
            rows = tuple(
                _frozen_in_place(np.concatenate([getattr(self, m), extra[m]])) for m in "ABC"
            )
            object.__setattr__(self, "_rows", rows)
        return self.__dict__["_rows"]

    @property
    def n_measurements(self) -> int:
        """Number of rows :meth:`measurements` returns (joint and paired held-still)."""
        extra = self._extra_rows()
        return self.n + (0 if extra is None else extra["A"].shape[0])

    def measurement_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Which group each row of :meth:`measurements` comes from, and its index there.

        Returns
        -------
        kind : ndarray of str, shape (N,)
            ``"joint"``, or the held-still kind (``"A"``, ``"C"``, ``"B"``: the constant
            measurement) of the row.
        index : ndarray of int, shape (N,)
            The row's index in its own arrays (``A``, or ``A_he``, ``A_fc``, ``A_fb``), from 0.
        """
        sizes = [("joint", self.n)]
        if self._extra_rows() is not None:
            sizes += [
                (kind, getattr(self, f"A_{sfx}").shape[0])
                for kind, (sfx, _) in HELD_STILL.items()
                if self.has_held_still(kind)
            ]
        kind = np.concatenate([np.full(m, k) for k, m in sizes])
        index = np.concatenate([np.arange(m) for _, m in sizes])
        return kind, index

    def as_measurements(self) -> CalibrationData:
        """A data set whose joint rows are :meth:`measurements` and that has no held-still group
        (itself where there are no paired held-still rows): what the refiner and the information
        are computed from."""
        if self._extra_rows() is None:
            return self
        # Rows of validated arrays: validating them again would change no bit (1.5-4 ms at
        # n = 120-150, twice a calibrate() call).
        rows = dict(zip("ABC", self.measurements()))
        fields = {f.name: f.default for f in dataclasses.fields(self)}
        fields.update(rows, name=self.name, metadata=dict(self.metadata))
        out = object.__new__(CalibrationData)
        for key, value in fields.items():
            object.__setattr__(out, key, value)
        return out

    def _extra_rows(self):
        """The paired held-still rows, ``{"A": (k, 4, 4), "B": ..., "C": ...}``, or None where
        there are none or they repeat joint rows (:meth:`measurements`); found once (the arrays
        are read-only)."""
        if "_extra" not in self.__dict__:
            object.__setattr__(self, "_extra", self._find_extra_rows())
        return self.__dict__["_extra"]

    def _find_extra_rows(self):
        if not self.held_still_paired:
            return None
        parts = [
            [getattr(self, f"{m}_{sfx}") for m in "ABC"]
            for kind, (sfx, _) in HELD_STILL.items()
            if self.has_held_still(kind)
        ]
        if not parts:
            return None
        rows = {m: np.concatenate([p[j] for p in parts]) for j, m in enumerate("ABC")}
        if _row_in(rows, {m: getattr(self, m) for m in "ABC"}).any():
            return None
        return rows

    def subset(self, index) -> CalibrationData:
        """The same data set with joint measurements ``index`` only (held-still groups kept)."""
        index = np.asarray(index)
        return replace(
            self, A=self.A[index], B=self.B[index], C=self.C[index], metadata=dict(self.metadata)
        )

    def split(self, fraction=0.5, rng=None) -> tuple[CalibrationData, CalibrationData]:
        """Random split of the joint measurements into (calibration, held-out)."""
        if not 0 < fraction < 1:
            raise ValueError(f"Expected `fraction` in (0, 1), got {fraction}")
        perm = np.random.default_rng(rng).permutation(self.n)
        k = int(round(fraction * self.n))
        return self.subset(np.sort(perm[:k])), self.subset(np.sort(perm[k:]))

    def __repr__(self):
        he = f", hand_eye={self.A_he.shape[0]}" if self.has_hand_eye else ""
        he += f", fixed_C={self.A_fc.shape[0]}" if self.has_fixed_C else ""
        he += f", fixed_B={self.A_fb.shape[0]}" if self.has_fixed_B else ""
        return f"CalibrationData(n={self.n}{he}{', name=' + repr(self.name) if self.name else ''})"


def _suffix(kind):
    if kind not in HELD_STILL:
        raise ValueError(
            f"Expected `kind` to be one of 'A', 'B', 'C' (the measurement held still), got {kind!r}"
        )
    return HELD_STILL[kind][0]


def _row_in(rows, pool):
    """Whether each row (A_i, B_i, C_i) of ``rows`` is bit for bit a row of ``pool``, (m,) bool.

    ``rows``, ``pool``: ``{"A": (m, 4, 4), "B": ..., "C": ...}``; one hashable key per row.
    """

    def keys(d):
        flat = np.ascontiguousarray(np.concatenate([d[m].reshape(len(d[m]), 16) for m in "ABC"], 1))
        return flat.view(np.dtype((np.void, flat.dtype.itemsize * 48))).ravel()

    return np.isin(keys(rows), keys(pool))


def _frozen(a):
    a = np.array(a)
    a.setflags(write=False)
    return a


def _frozen_in_place(a):
    a.setflags(write=False)
    return a
