"""JSON output: the one conversion of the toolkit's values (numpy arrays and scalars) to JSON.

Everything the toolkit writes as JSON (``axbycz ... --json``, :meth:`relax.Estimate.to_dict`, a
study's ``trials.jsonl`` and ``runs.json``) goes through these names, so that an array, a numpy
scalar or a non-finite number is written the same way everywhere.

- :func:`to_jsonable` converts a value ahead of time (nested dicts, lists and tuples; arrays to
  nested lists; numpy scalars to Python ones), with a chosen policy for non-finite floats;
- :class:`Encoder` converts while encoding, for values built by hand: arrays and numpy scalars as
  above, anything else by ``str``;
- :func:`dumps` and :func:`dump` encode with :class:`Encoder`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["to_jsonable", "nan_to_none", "Encoder", "dumps", "dump"]

_NUMPY_SCALARS = (np.floating, np.integer, np.bool_)


def nan_to_none(value: float):
    """Non-finite policy of tables: NaN is written ``null``, infinities stay (``Infinity``)."""
    return None if math.isnan(value) else value


def to_jsonable(obj, nonfinite=str):
    """A copy of ``obj`` that :func:`json.dumps` encodes without a ``default``.

    Parameters
    ----------
    obj : object
        Dicts (keys made ``str``), lists and tuples (made lists) are converted recursively;
        arrays become nested lists and numpy scalars Python ones; anything else is kept.
    nonfinite : callable, optional
        Applied to each non-finite scalar float (not to array entries): ``str`` (the default)
        writes ``"nan"``, ``"inf"``, ``"-inf"``; :func:`nan_to_none` writes NaN as ``null``.

    Returns
    -------
    object
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v, nonfinite) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, nonfinite) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, _NUMPY_SCALARS):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return nonfinite(obj)
    return obj


class Encoder(json.JSONEncoder):
    """Arrays as nested lists, numpy scalars as Python ones, any other object as its ``str``."""

    def default(self, o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, _NUMPY_SCALARS):
            return o.item()
        return str(o)


def dumps(obj, **kwargs) -> str:
    """``json.dumps`` with :class:`Encoder`; ``kwargs`` as for :func:`json.dumps` (``indent``)."""
    return json.dumps(obj, cls=Encoder, **kwargs)


def dump(obj, path, **kwargs) -> Path:
    """Write :func:`dumps` of ``obj`` to the file ``path`` (replaced); returns the path."""
    path = Path(path)
    path.write_text(dumps(obj, **kwargs))
    return path
