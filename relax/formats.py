"""Readers for the formats the field's public data comes in, to :class:`relax.CalibrationData`.

Each measured transform (A: navigation robot, B: tracker, C: operation robot) comes from one
file, in one of three layouts, told apart by content:

- **stacked matrices** (text): ``n * 4`` lines of 4 numbers, the 4x4 matrices one below the
  other (as ``numpy.savetxt``, MATLAB's ``dlmwrite`` and C++ tools write them); separators are
  spaces, tabs, commas or semicolons; ``#`` and ``%`` start comments; blank lines are ignored;
- **poses** (text): one pose per line, position x y z then a quaternion, in the order
  ``quat_order`` (``"xyzw"``, ROS and scipy, by default; or ``"wxyz"``). With a header line
  (plain, or a ``#`` / ``%`` comment naming quaternion columns, as ``numpy.savetxt`` and
  ``rostopic echo -p`` write it) the columns are found by name instead (``x``, ``tx``,
  ``*.position.x``, ``*.translation.x`` and ``qx``, ``*.orientation.x``, ``*.rotation.x``, as
  ROS tools and pose CSVs name them), and other columns (time stamps, frame ids) are ignored;
- **MATLAB** ``.mat`` (by suffix): a 4x4xn or nx4x4 numeric array, or a cell array of 4x4
  matrices, under the variable ``mat_key``; a cell array of such cell arrays (as the NAO files of
  Ma et al. 2018 hold their held-still groups) gives one still pose per outer cell.

Rotations are projected onto SO(3) (the nearest rotation, undoing the rounding of a printed file)
and the largest deviation ``max |R^T R - I|`` is reported; a matrix further than
:data:`relax.validation.ORTHO_REFUSE_TOL` from a rotation, a reflection, or a bottom row other
than ``0 0 0 1`` is an error naming the file and the matrix. Quaternions are normalised (a norm
off by more than the same tolerance is an error). See ``docs/file-formats.md``.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .data import HELD_STILL, CalibrationData
from .quaternion import matrix_from_quaternion
from .se3 import inverse_transform, make_transform
from .so3 import project_so3
from .units import mm_to_m
from .validation import ORTHO_REFUSE_TOL, bottom_row_defects, rotation_defects

__all__ = [
    "Stack",
    "read_transforms",
    "read_matrices",
    "read_poses",
    "read_mat",
    "read_triple",
    "add_measurements",
    "parse_group",
    "UNITS",
]

#: Translation units a file may be in, and the factor to metres.
UNITS = {"m": 1.0, "mm": float(mm_to_m(1.0))}
QUAT_ORDERS = ("xyzw", "wxyz")
_SEPARATORS = re.compile(r"[,;\s]+")
_COMMENT = re.compile(r"[#%]")


@dataclass(frozen=True)
class Stack:
    """Transforms read from one file.

    Attributes
    ----------
    T : ndarray, shape (n, 4, 4)
        The transforms, metres, rotations projected onto SO(3).
    group : ndarray of int, shape (n,), or None
        Still pose of each transform when the file groups them (nested MATLAB cells), else None.
    deviation : float
        Largest ``max |R^T R - I|`` of the rotations as read, what the projection removed
        (about 1e-16 for poses, whose quaternions are normalised).
    source : str
        The file's name, for messages.
    """

    T: np.ndarray
    group: np.ndarray | None
    deviation: float
    source: str


def read_transforms(
    path, name="T", *, mat_key=None, quat_order="xyzw", units="m", invert=False
) -> Stack:
    """Read one measured transform's file, whichever of the module's layouts it is in.

    Parameters
    ----------
    path : path
        A ``.mat`` file, or a text file of stacked 4x4 matrices or of poses.
    name : str
        What the file holds (``"A"``, ``"B"``, ``"C"``), for messages.
    mat_key : str, optional
        The variable of a ``.mat`` file; may be omitted when the file holds one.
    quat_order : {"xyzw", "wxyz"}
        Quaternion order of a pose file without a header.
    units : {"m", "mm"}
        Units of the file's translations; converted to metres.
    invert : bool
        The file holds the inverse transforms (the other frame convention): invert them.

    Returns
    -------
    Stack
    """
    if units not in UNITS:
        raise ValueError(f"Expected `units` to be one of {', '.join(UNITS)}, got {units!r}")
    if quat_order not in QUAT_ORDERS:
        raise ValueError(
            f"Expected `quat_order` to be one of {', '.join(QUAT_ORDERS)}, got {quat_order!r}"
        )
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"Expected `{name}` to be an existing file, got {str(path)!r}")
    if path.suffix.lower() == ".mat":
        raw, group = read_mat(path, name, mat_key)
    else:
        raw, group = _read_text(path, name, quat_order), None
    T, dev = _as_rotations(raw, name, path.name)
    T[:, :3, 3] *= UNITS[units]
    if invert:
        T = inverse_transform(T)
    return Stack(T, group, dev, path.name)


# --- text ---------------------------------------------------------------------------------


def _lines(path):
    """``(line number, [fields])`` of the non-blank lines: comments dropped, a header kept."""
    with open(path, encoding="utf-8-sig") as fh:
        for k, line in enumerate(fh, start=1):
            header = _header_fields(line)
            text = _COMMENT.split(line, maxsplit=1)[0]
            fields = header or [f for f in _SEPARATORS.split(text.strip()) if f]
            if fields:
                yield k, fields


def _header_fields(line):
    """The column names of a commented header line, else None.

    ``rostopic echo -p`` writes its header as ``%time,field...`` and ``numpy.savetxt`` as
    ``# x,y,z,...``: read as comments, a quaternion's order would silently fall back to the
    default, so a comment line naming quaternion columns is a header.
    """
    if not _COMMENT.match(line):
        return None
    fields = [f for f in _SEPARATORS.split(line.lstrip("#% \t").strip()) if f]
    names = {f.lower() for f in fields}
    quaternion = set().union(*_QUATERNION.values())
    dotted = any(n.endswith(d + c) for n in names for d in _QUATERNION_DOTTED for c in "xyzw")
    if fields and not any(_is_number(f) for f in fields) and (names & quaternion or dotted):
        return fields
    return None


def _numbers(fields, line, name, source):
    try:
        return [float(f) for f in fields]
    except ValueError:
        bad = next(f for f in fields if not _is_number(f))
        raise ValueError(
            f"Expected numbers in `{name}` file {source!r}, got {bad!r} on line {line}"
        ) from None


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def _read_text(path, name, quat_order):
    lines = list(_lines(path))
    if not lines:
        raise ValueError(f"Expected measurements in `{name}` file {path.name!r}, got none")
    first = lines[0][1]
    if not all(_is_number(f) for f in first):
        return read_poses(path, name, quat_order, lines=lines)
    if len(first) == 4:
        return read_matrices(path, name, lines=lines)
    if len(first) == 7:
        return read_poses(path, name, quat_order, lines=lines)
    raise ValueError(
        f"Expected 4 numbers per line (stacked 4x4 matrices) or 7 (x y z and a quaternion) in "
        f"`{name}` file {path.name!r}, got {len(first)} on line {lines[0][0]}"
    )


def read_matrices(path, name="T", lines=None) -> np.ndarray:
    """Stacked 4x4 matrices: ``n * 4`` lines of 4 numbers.

    Parameters
    ----------
    path : path
    name : str
        For messages.
    lines : list, optional
        The file's parsed lines, when already read.

    Returns
    -------
    ndarray, shape (n, 4, 4)
        As written (bottom rows checked, rotations not yet projected).
    """
    path = Path(path)
    lines = list(_lines(path)) if lines is None else lines
    rows = []
    for k, fields in lines:
        if len(fields) != 4:
            raise ValueError(
                f"Expected 4 numbers per line in `{name}` file {path.name!r} (stacked 4x4 "
                f"matrices), got {len(fields)} on line {k}"
            )
        rows.append(_numbers(fields, k, name, path.name))
    if not rows or len(rows) % 4:
        raise ValueError(
            f"Expected a multiple of 4 rows of numbers in `{name}` file {path.name!r} (stacked "
            f"4x4 matrices), got {len(rows)}"
        )
    T = np.array(rows).reshape(-1, 4, 4)
    bad = bottom_row_defects(T)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"Expected the bottom row of matrix {i} in `{name}` file {path.name!r} (line "
            f"{lines[4 * i + 3][0]}) to be 0 0 0 1, got {' '.join(f'{v:g}' for v in T[i, 3])}"
        )
    return T


_POSITION = {a: {a, f"t{a}", f"p{a}", f"pos_{a}", f"position_{a}"} for a in "xyz"}
_POSITION_DOTTED = ("position.", "translation.")
_QUATERNION = {c: {f"q{c}", f"quat_{c}", f"orientation_{c}", f"rotation_{c}"} for c in "xyzw"}
_QUATERNION_DOTTED = ("orientation.", "rotation.")


def _column(header, label, exact, dotted, suffix, name, source):
    hits = [
        k for k, h in enumerate(header) if h in exact or any(h.endswith(d + suffix) for d in dotted)
    ]
    if len(hits) != 1:
        what = "no column" if not hits else f"{len(hits)} columns"
        accepted = ", ".join(sorted(exact) + [f"*{d}{suffix}" for d in dotted])
        raise ValueError(
            f"Expected one column for {label} ({accepted}) in the header of `{name}` file "
            f"{source!r}, got {what} among {', '.join(header)}"
        )
    return hits[0]


def read_poses(path, name="T", quat_order="xyzw", lines=None) -> np.ndarray:
    """Poses, one per line: x y z and a quaternion (or columns named in a header line).

    Parameters
    ----------
    path : path
    name : str
        For messages.
    quat_order : {"xyzw", "wxyz"}
        Quaternion order when the file has no header; a header's names decide otherwise.
    lines : list, optional
        The file's parsed lines, when already read.

    Returns
    -------
    ndarray, shape (n, 4, 4)
        Rotations of the normalised quaternions (exact rotations).
    """
    path = Path(path)
    lines = list(_lines(path)) if lines is None else lines
    first = lines[0][1]
    if all(_is_number(f) for f in first):
        width = 7
        xyz = [0, 1, 2]
        q = [6, 3, 4, 5] if quat_order == "xyzw" else [3, 4, 5, 6]  # -> w, x, y, z
    else:
        header = [h.strip().lower() for h in first]
        width = len(header)
        xyz = [
            _column(header, a, _POSITION[a], _POSITION_DOTTED, a, name, path.name) for a in "xyz"
        ]
        q = [
            _column(header, f"q{c}", _QUATERNION[c], _QUATERNION_DOTTED, c, name, path.name)
            for c in "wxyz"
        ]
        lines = lines[1:]
    if not lines:
        raise ValueError(f"Expected poses in `{name}` file {path.name!r}, got none")
    values = []
    for k, fields in lines:
        if len(fields) != width:
            raise ValueError(
                f"Expected {width} fields per line in `{name}` file {path.name!r} (x y z and a "
                f"quaternion), got {len(fields)} on line {k}"
            )
        row = [fields[j] for j in xyz + q]
        values.append(_numbers(row, k, name, path.name))
    v = np.array(values)
    norm = np.linalg.norm(v[:, 3:], axis=1)
    bad = np.abs(norm - 1.0) > ORTHO_REFUSE_TOL
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"Expected unit quaternions in `{name}` file {path.name!r}, got norm {norm[i]:.6g} "
            f"on line {lines[i][0]}"
        )
    return make_transform(matrix_from_quaternion(v[:, 3:]), v[:, :3])


# --- MATLAB -------------------------------------------------------------------------------


def read_mat(path, name="T", key=None):
    """Transforms from a MATLAB ``.mat`` file (v7 or older; scipy cannot read v7.3).

    Parameters
    ----------
    path : path
    name : str
        For messages.
    key : str, optional
        The variable; may be omitted when the file holds exactly one.

    Returns
    -------
    T : ndarray, shape (n, 4, 4)
        As stored (bottom rows checked, rotations not yet projected).
    group : ndarray of int, shape (n,), or None
        The outer cell of each transform for a cell array of cell arrays, else None.
    """
    from scipy.io import loadmat

    path = Path(path)
    try:
        variables = loadmat(os.fspath(path))
    except NotImplementedError:  # scipy's answer to an HDF5-based v7.3 file
        raise ValueError(
            f"Expected a MATLAB v7 (or older) file for `{name}`, got the v7.3 (HDF5) file "
            f"{path.name!r}: save it with save(..., '-v7')"
        ) from None
    except Exception as exc:  # scipy raises several types for a damaged or foreign file
        raise ValueError(
            f"Expected a readable .mat file for `{name}`, got {path.name!r}: {exc}"
        ) from None
    keys = sorted(k for k in variables if not k.startswith("__"))
    if key is None:
        if len(keys) != 1:
            raise ValueError(
                f"Expected `mat_key` (--mat-key) for `{name}` file {path.name!r}, which holds "
                f"{len(keys)} variables: {', '.join(keys)}"
            )
        key = keys[0]
    if key not in variables or key.startswith("__"):
        raise ValueError(
            f"Expected `mat_key` (--mat-key) for `{name}` to be one of {', '.join(keys)} "
            f"(the variables of {path.name!r}), got {key!r}"
        )
    what = f"`{name}` ({path.name!r}, variable {key!r})"
    value = variables[key]
    if value.dtype == object:
        cells = [np.asarray(c) for c in value.ravel(order="F")]  # MATLAB's column-major order
        if cells and all(c.dtype == object for c in cells):
            parts = [_numeric_cells(c, what) for c in cells]
            group = np.concatenate([np.full(len(p), k) for k, p in enumerate(parts)])
            return _checked_bottom(np.concatenate(parts), what), group
        return _checked_bottom(_numeric_cells(value, what), what), None
    return _checked_bottom(_numeric_stack(value, what), what), None


def _numeric_cells(cell, what):
    """A cell array of 4x4 matrices (or of numeric stacks) as one (n, 4, 4) stack."""
    parts = []
    for c in np.asarray(cell, dtype=object).ravel(order="F"):
        c = np.asarray(c)
        if c.dtype == object or not np.issubdtype(c.dtype, np.number):
            raise ValueError(
                f"Expected {what} to hold 4x4 numeric matrices in its cells, got a {c.dtype} cell"
            )
        parts.append(_numeric_stack(c, what))
    if not parts:
        raise ValueError(f"Expected {what} to hold matrices, got an empty cell array")
    return np.concatenate(parts)


def _numeric_stack(a, what):
    """(n, 4, 4) from a 4x4, 4x4xn (MATLAB's usual layout) or nx4x4 array."""
    a = np.asarray(a, dtype=float)
    if a.shape == (4, 4):
        return a[None]
    if a.ndim == 3 and a.shape[:2] == (4, 4) and a.shape[2] != 4:
        return np.moveaxis(a, 2, 0)
    if a.ndim == 3 and a.shape[1:] == (4, 4) and a.shape[0] != 4:
        return a
    if a.shape == (4, 4, 4):
        # 4x4x4 reads both ways; the bottom rows tell: 4x4xn needs a[3, 3, :] = 1 1 1 1, nx4x4
        # needs a[3, 3, :] = 0 0 0 1, and no array has both.
        return np.moveaxis(a, 2, 0) if np.allclose(a[3, 3, :], 1.0) else a
    raise ValueError(f"Expected {what} to be a 4x4xn or nx4x4 array, got shape {a.shape}")


def _checked_bottom(T, what):
    bad = bottom_row_defects(T)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"Expected the bottom row of matrix {i} of {what} to be 0 0 0 1, "
            f"got {' '.join(f'{v:g}' for v in T[i, 3])}"
        )
    return T


# --- rotations ----------------------------------------------------------------------------


def _as_rotations(T, name, source):
    """A float copy with exact bottom rows and rotations projected onto SO(3); max deviation."""
    T = np.array(T, dtype=float)
    if not np.isfinite(T).all():
        i = int(np.argmax(~np.isfinite(T).all(axis=(1, 2))))
        raise ValueError(f"Expected finite numbers in `{name}` file {source!r}, matrix {i}")
    T[:, 3, :] = [0.0, 0.0, 0.0, 1.0]
    dev, det, bad = rotation_defects(T)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"Expected rotations in `{name}` file {source!r}, but matrix {i} is not one: "
            f"max|R^T R - I| = {dev[i]:.3g} (tolerance {ORTHO_REFUSE_TOL:g}), det = {det[i]:.6g}"
        )
    T[:, :3, :3] = project_so3(T[:, :3, :3])
    return T, float(dev.max())


# --- data sets ----------------------------------------------------------------------------

_GROUP_LABELS = {label: kind for kind, (_, label) in HELD_STILL.items()}
_GROUP_LABELS["fixed_A"] = "A"  # as relax.io reads it


def parse_group(label):
    """``(kind, K)`` of a group label: ``(None, None)`` for ``"joint"``.

    Parameters
    ----------
    label : str
        ``"joint"``, or ``"hand_eye"`` (``"fixed_A"``), ``"fixed_C"``, ``"fixed_B"``, optionally
        with ``":K"`` (K >= 0) naming the still pose; see ``docs/file-formats.md``.

    Returns
    -------
    kind : {"A", "B", "C"} or None
    K : int or None
        None when the label names no still pose.
    """
    text = str(label).strip()
    if text == "joint":
        return None, None
    head, sep, k = text.partition(":")
    if head in _GROUP_LABELS and (not sep or k.isdigit()):
        return _GROUP_LABELS[head], (int(k) if sep else None)
    raise ValueError(
        f"Expected `group` to be 'joint' or one of {', '.join(_GROUP_LABELS)} (optionally "
        f"':K' with K >= 0), got {label!r}"
    )


def read_triple(paths, *, mat_key=None, quat_order="xyzw", units="m", invert=""):
    """Read the A, B and C files of one set of measurements.

    Parameters
    ----------
    paths : dict
        ``{"A": path, "B": path, "C": path}``.
    mat_key : str or dict, optional
        The variable of the ``.mat`` files: one name for all, or ``{"A": name, ...}``.
    quat_order, units
        As for :func:`read_transforms`, for all three files.
    invert : str
        Which of ``"ABC"`` the files hold inverted (the other frame convention).

    Returns
    -------
    dict
        ``{"A": Stack, "B": Stack, "C": Stack}``, of equal counts.
    """
    bad = set(invert) - set("ABC")
    if bad:
        raise ValueError(f"Expected `invert` to name some of A, B, C, got {''.join(sorted(bad))}")
    keys = mat_key if isinstance(mat_key, dict) else dict.fromkeys("ABC", mat_key)
    stacks = {
        m: read_transforms(
            paths[m],
            m,
            mat_key=keys.get(m),
            quat_order=quat_order,
            units=units,
            invert=m in invert,
        )
        for m in "ABC"
    }
    counts = {m: s.T.shape[0] for m, s in stacks.items()}
    if len(set(counts.values())) != 1:
        got = ", ".join(f"{counts[m]} in {m} ({stacks[m].source!r})" for m in "ABC")
        raise ValueError(f"Expected A, B and C to hold the same number of transforms, got {got}")
    grouped = [(m, s.group) for m, s in stacks.items() if s.group is not None]
    for m, g in grouped[1:]:
        if not np.array_equal(g, grouped[0][1]):
            raise ValueError(
                f"Expected the cells of {grouped[0][0]} and {m} to group the transforms alike, "
                f"got {np.bincount(grouped[0][1]).tolist()} and {np.bincount(g).tolist()}"
            )
    return stacks


def add_measurements(data, stacks, group="joint", name="") -> CalibrationData:
    """A data set with one more set of measurements (joint, or a held-still group).

    Parameters
    ----------
    data : CalibrationData or None
        The data set to add to; None to start one (from joint measurements).
    stacks : dict
        ``{"A": Stack, "B": Stack, "C": Stack}`` as :func:`read_triple` returns.
    group : str
        ``"joint"`` or a held-still label (:func:`parse_group`). A label without ``:K`` starts
        a new still pose (numbered after those ``data`` has), or, when the files group their
        transforms (nested MATLAB cells), one new still pose per group; ``:K`` numbers them
        from K.
    name : str
        Name of a new data set.

    Returns
    -------
    CalibrationData
        A new data set; ``data`` is not modified.
    """
    kind, k = parse_group(group)
    A, B, C = (stacks[m].T for m in "ABC")
    if kind is None:
        if data is None:
            return CalibrationData(A, B, C, name=name)
        return replace(
            data,
            A=np.concatenate([data.A, A]),
            B=np.concatenate([data.B, B]),
            C=np.concatenate([data.C, C]),
        )
    if data is None:
        raise ValueError(
            f"Expected joint measurements before the held-still group {group!r}: a data set "
            f"needs at least one (convert the joint measurements first, then add the group)"
        )
    sfx = HELD_STILL[kind][0]
    local = next((s.group for s in stacks.values() if s.group is not None), None)
    local = np.zeros(A.shape[0], dtype=int) if local is None else local
    old = getattr(data, f"{sfx}_group")
    if k is None:
        k = 0 if old is None else int(old.max()) + 1
    fields = {f"{m}_{sfx}": T for m, T in zip("ABC", (A, B, C))}
    fields[f"{sfx}_group"] = k + local
    if old is not None:
        fields = {f: np.concatenate([getattr(data, f), v]) for f, v in fields.items()}
    return replace(data, **fields)
