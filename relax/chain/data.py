"""A data set of any chain: named streams of transforms, one per measurement."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..validation import check_transforms

__all__ = ["ChainData"]


@dataclass(frozen=True, eq=False)
class ChainData:
    """Measurements of a chain: ``streams[name][i]`` is stream ``name`` at measurement i.

    Parameters
    ----------
    streams : mapping of str to array_like, shape (n, 4, 4)
        Every stream the same length; validated (:func:`relax.validation.check_transforms`) and
        stored as read-only float64 copies, so nothing the caller passed is modified afterwards.
    name : str
    metadata : dict
    """

    streams: dict
    name: str = ""
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.streams, dict) or not self.streams:
            raise ValueError(
                f"Expected `streams` to be a non-empty dict of name -> (n, 4, 4), got "
                f"{type(self.streams).__name__}"
            )
        checked, n = {}, None
        for key, T in self.streams.items():
            a = np.array(check_transforms(T, f"streams[{key!r}]"), dtype=float)
            if n is not None and len(a) != n:
                raise ValueError(
                    f"Expected every stream to have {n} measurements, got {len(a)} in "
                    f"`streams[{key!r}]`"
                )
            n = len(a)
            a.flags.writeable = False
            checked[str(key)] = a
        object.__setattr__(self, "streams", checked)

    @classmethod
    def from_arrays(cls, name="", metadata=None, **streams) -> ChainData:
        """``ChainData.from_arrays(A=..., B=...)``."""
        return cls(dict(streams), name=name, metadata=dict(metadata or {}))

    @classmethod
    def from_calibration(cls, data) -> ChainData:
        """The A, B, C streams of a :class:`relax.data.CalibrationData`: every row of
        :meth:`~relax.data.CalibrationData.measurements` (joint and paired held-still rows)."""
        A, B, C = data.measurements()[:3]
        return cls({"A": A, "B": B, "C": C}, name=data.name, metadata=dict(data.metadata))

    @property
    def n(self) -> int:
        return len(next(iter(self.streams.values())))

    def __len__(self):
        return self.n

    def __getitem__(self, name):
        return self.streams[name]

    def subset(self, index) -> ChainData:
        """The measurements ``index`` (ints or a boolean mask) of every stream."""
        index = np.asarray(index)
        return ChainData(
            {k: v[index] for k, v in self.streams.items()},
            name=self.name,
            metadata=self.metadata,
        )

    def require(self, chain):
        """The streams of ``chain`` (a dict), or a ValueError naming the missing ones."""
        missing = [s for s in chain.streams if s not in self.streams]
        if missing:
            raise ValueError(
                f"Expected the data to have the streams of {chain.equation!r} "
                f"({', '.join(chain.streams)}), missing {', '.join(missing)}; the data have "
                f"{', '.join(sorted(self.streams))}"
            )
        return {s: self.streams[s] for s in chain.streams}
