"""Reading and writing calibration data sets (CSV, ``.npz``, the NAO ``.mat`` files).

CSV: one row per measurement, header required; either quaternion columns
``{A,B,C}_{tx,ty,tz,qw,qx,qy,qz}`` (scalar first, metres) or matrix columns
``{A,B,C}_r{0..2}c{0..3}`` (top three rows, row-major). An optional ``group``
column says ``joint`` (default, both robots moving) or names a held-still
group: ``hand_eye`` (navigation robot held still, A constant; ``fixed_A`` is
read as a synonym), ``fixed_C`` (operation robot held still) or ``fixed_B``
(tool held still in the tracker); ``hand_eye:K``, ``fixed_C:K``, ``fixed_B:K``
name the K-th still pose when there are several. See ``docs/file-formats.md``.
"""

from __future__ import annotations

import csv
import os
import re
import warnings
from pathlib import Path

import numpy as np

from .chain.data import ChainData
from .data import HELD_STILL, CalibrationData
from .errors import ReorthonormalisedWarning
from .quaternion import matrix_from_quaternion, quaternion_from_matrix
from .se3 import make_transform
from .validation import precision_tolerance, reorthonormalise, significant_digits

__all__ = [
    "load",
    "save",
    "load_csv",
    "save_csv",
    "load_npz",
    "save_npz",
    "load_nao",
    "read_csv_table",
    "load_streams",
    "save_streams",
    "stream_names",
]

_Q_FIELDS = ("tx", "ty", "tz", "qw", "qx", "qy", "qz")
_M_FIELDS = tuple(f"r{i}c{j}" for i in range(3) for j in range(4))


def load(path) -> CalibrationData:
    """Load a data set, choosing the reader by the file's suffix (``.csv``, ``.npz``)."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"Expected `path` to be an existing file, got {str(path)!r}")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return load_csv(path)
    if suffix == ".npz":
        return load_npz(path)
    raise ValueError(f"Expected `path` to end in .csv or .npz, got {path.name!r}")


def save(data: CalibrationData, path, overwrite=False) -> Path:
    """Save a data set by suffix; refuses to overwrite an existing file unless asked."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise ValueError(f"Refusing to overwrite existing file {str(path)!r} (pass overwrite=True)")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        save_csv(data, path)
    elif suffix == ".npz":
        save_npz(data, path)
    else:
        raise ValueError(f"Expected `path` to end in .csv or .npz, got {path.name!r}")
    return path


# --- CSV ----------------------------------------------------------------------------------


_LABELS = {label: kind for kind, (_, label) in HELD_STILL.items()}
_LABELS["fixed_A"] = "A"  # read as a synonym of hand_eye


def _parse_group(value, row):
    """``(kind, K)``: kind ``None`` for joint rows, else the held-still kind ("A", "B", "C")."""
    v = (value or "joint").strip()
    if v == "joint":
        return None, -1
    label, sep, k = v.partition(":")
    if label in _LABELS:
        if not sep:
            return _LABELS[label], 0
        if k.isdigit():
            return _LABELS[label], int(k)
    raise ValueError(
        f"Expected `group` in row {row} to be 'joint' or one of 'hand_eye', 'fixed_C', 'fixed_B' "
        f"(optionally ':K' with K >= 0), got {value!r}"
    )


def read_csv_table(path):
    """The header (stripped names) and the non-blank rows of a CSV file with a header row."""
    path = Path(path)
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"Expected a header row in {path.name!r}, got an empty file") from None
        rows = [r for r in reader if any(cell.strip() for cell in r)]
    return header, rows


def _read_cells(rows, header, col, names, path, finite=False):
    """The numbers of columns ``names`` (n, len(names)), and per stream (the column's prefix) the
    most significant digits any of its rotation-matrix cells was printed with."""
    values = np.empty((len(rows), len(names)))
    rotation_cells = {
        name: name.rsplit("_", 1)[0]
        for name in names
        if re.fullmatch(r".+_r[0-2]c[0-2]", name) is not None
    }
    digits = dict.fromkeys((n.rsplit("_", 1)[0] for n in names), 0)
    for r, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise ValueError(
                f"Expected {len(header)} fields in row {r} of {path.name!r}, got {len(row)}"
            )
        for k, name in enumerate(names):
            cell = row[col[name]].strip()
            try:
                values[r - 2, k] = float(cell)
            except ValueError:
                raise ValueError(
                    f"Expected a number for `{name}` in row {r} of {path.name!r}, got {cell!r}"
                ) from None
            if finite and not np.isfinite(values[r - 2, k]):
                raise ValueError(
                    f"Expected a finite number for `{name}` in row {r} of {path.name!r}, "
                    f"got {cell!r}"
                )
            if name in rotation_cells:
                m = rotation_cells[name]
                digits[m] = max(digits[m], significant_digits(cell))
    return values, digits


def _cell_transforms(v, layout, m, digits, path):
    """Stream ``m``'s transforms (n, 4, 4) from its cells ``v`` (n, 7) or (n, 12)."""
    if layout == "quaternion":
        q = v[:, 3:7]
        qn = np.linalg.norm(q, axis=1)
        bad = ~np.isfinite(qn) | (np.abs(qn - 1) > 1e-3)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(
                f"Expected unit quaternions in `{m}_q*`, got norm {qn[i]:.6g} "
                f"in row {i + 2} of {path.name!r}"
            )
        return make_transform(matrix_from_quaternion(q), v[:, :3])
    top = v.reshape(-1, 3, 4)
    T = np.concatenate([top, np.broadcast_to([0.0, 0, 0, 1], (len(v), 1, 4))], axis=1)
    # Rounding to the printed digits is no finding: project silently up to what it explains,
    # once here for all rows, so that no later step (subsets, refits) sees it again.
    return reorthonormalise(
        T,
        m,
        precision_tolerance(digits=digits),
        f", what {digits} printed significant digits explain",
        stacklevel=4,
    )


def load_csv(path) -> CalibrationData:
    """Read the CSV format described in this module's docstring."""
    path = Path(path)
    header, rows = read_csv_table(path)
    if not rows:
        raise ValueError(f"Expected at least one measurement row in {path.name!r}, got none")
    col = {h: k for k, h in enumerate(header)}
    if all(f"{m}_{f}" in col for m in "ABC" for f in _Q_FIELDS):
        layout = "quaternion"
    elif all(f"{m}_{f}" in col for m in "ABC" for f in _M_FIELDS):
        layout = "matrix"
    else:
        missing = [f"A_{f}" for f in _Q_FIELDS if f"A_{f}" not in col] + [
            f"{m}_{f}" for m in "BC" for f in _Q_FIELDS if f"{m}_{f}" not in col
        ]
        raise ValueError(
            f"Expected CSV columns {{A,B,C}}_{{tx,ty,tz,qw,qx,qy,qz}} "
            f"or {{A,B,C}}_r{{0..2}}c{{0..3}} in {path.name!r}; "
            f"missing e.g. {', '.join(missing[:4])}"
        )
    fields = _Q_FIELDS if layout == "quaternion" else _M_FIELDS
    values, digits = _read_cells(
        rows, header, col, [f"{m}_{f}" for m in "ABC" for f in fields], path
    )
    parsed = [
        _parse_group(row[col["group"]] if "group" in col else "", r)
        for r, row in enumerate(rows, 2)
    ]
    kinds = np.array([k or "" for k, _ in parsed])
    groups = np.array([g for _, g in parsed], dtype=int)
    per = len(fields)
    mats = {
        m: _cell_transforms(values[:, j * per : (j + 1) * per], layout, m, digits[m], path)
        for j, m in enumerate("ABC")
    }
    joint = kinds == ""
    if not joint.any():
        raise ValueError(
            f"Expected at least one 'joint' measurement in {path.name!r}, got only held-still rows"
        )
    kw = {}
    for kind, (sfx, _) in HELD_STILL.items():
        rows_k = kinds == kind
        if rows_k.any():
            kw.update({f"{m}_{sfx}": mats[m][rows_k] for m in "ABC"})
            kw[f"{sfx}_group"] = groups[rows_k]
    return CalibrationData(
        mats["A"][joint], mats["B"][joint], mats["C"][joint], name=path.stem, **kw
    )


def _rows(A, B, C, label, layout):
    out = []
    for i in range(A.shape[0]):
        row = [label if isinstance(label, str) else label[i]]
        for T in (A[i], B[i], C[i]):
            if layout == "quaternion":
                row += list(T[:3, 3]) + list(quaternion_from_matrix(T[:3, :3]))
            else:
                row += list(T[:3, :].ravel())
        out.append(row)
    return out


def save_csv(data: CalibrationData, path, layout="quaternion"):
    """Write the CSV format (``layout`` 'quaternion' or 'matrix') at full precision.

    A CSV row is one triple, so its held-still rows read back as paired: a data set whose
    held-still rows are not (``held_still_paired=False``) is refused (write ``.npz``).
    """
    if not data.held_still_paired and any(data.has_held_still(k) for k in HELD_STILL):
        raise ValueError(
            "Expected a data set with paired held-still rows for CSV (one row is one triple), "
            "got `held_still_paired=False`: save it as .npz, which records it"
        )
    fields = _Q_FIELDS if layout == "quaternion" else _M_FIELDS
    header = ["group"] + [f"{m}_{f}" for m in "ABC" for f in fields]
    rows = _rows(data.A, data.B, data.C, "joint", layout)
    for kind, (sfx, label) in HELD_STILL.items():
        if data.has_held_still(kind):
            g = getattr(data, f"{sfx}_group")
            one = np.all(g == 0)
            labels = [label if one else f"{label}:{k}" for k in g]
            rows += _rows(*(getattr(data, f"{m}_{sfx}") for m in "ABC"), labels, layout)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in rows:
            w.writerow([row[0]] + [repr(float(x)) for x in row[1:]])


# --- npz ----------------------------------------------------------------------------------


def load_npz(path) -> CalibrationData:
    """Read arrays ``A``, ``B``, ``C`` and optionally the held-still groups.

    Hand-eye (A fixed): ``A_he``, ``B_he``, ``C_he``, ``he_group``; C fixed:
    ``A_fc``, ``B_fc``, ``C_fc``, ``fc_group``; B fixed: ``A_fb``, ``B_fb``,
    ``C_fb``, ``fb_group`` (the ``*_group`` arrays optional).
    """
    path = Path(path)
    arrays = _read_npz(path)
    missing = [k for k in "ABC" if k not in arrays]
    if missing:
        raise ValueError(f"Expected arrays A, B, C in {path.name!r}, missing {', '.join(missing)}")
    keys = [f"{m}_{sfx}" for sfx, _ in HELD_STILL.values() for m in "ABC"]
    _npz_precision(arrays, ["A", "B", "C"] + keys)
    keys += [f"{sfx}_group" for sfx, _ in HELD_STILL.values()]
    paired = arrays.get("held_still_paired", np.array(True))
    if paired.shape != () or paired.dtype != bool:
        raise ValueError(
            f"Expected `held_still_paired` in {path.name!r} to be one bool, "
            f"got {paired.dtype} {paired.shape}"
        )
    return CalibrationData(
        arrays["A"],
        arrays["B"],
        arrays["C"],
        **{k: arrays[k] for k in keys if k in arrays},
        name=path.stem,
        held_still_paired=bool(paired),
    )


def _read_npz(path):
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as exc:  # zipfile / format errors: report them as a bad file
        raise ValueError(f"Expected a readable .npz file at {str(path)!r}: {exc}") from None


def _is_transforms(a):
    return a is not None and a.ndim == 3 and a.shape[1:] == (4, 4)


def _npz_precision(arrays, keys):
    """Project the transforms ``keys`` of ``arrays`` onto SE(3) in place, silently up to what
    their storage's precision explains (float32, a single-precision tool)."""
    for k in keys:
        a = arrays.get(k)
        if _is_transforms(a) and np.isfinite(a).all():
            arrays[k] = reorthonormalise(
                np.array(a, dtype=float),
                k,
                precision_tolerance(dtype=a.dtype),
                f", what {a.dtype} storage explains" if a.dtype != np.float64 else "",
                stacklevel=4,
            )


def save_npz(data: CalibrationData, path):
    arrays = dict(A=data.A, B=data.B, C=data.C)
    for kind, (sfx, _) in HELD_STILL.items():
        if data.has_held_still(kind):
            arrays.update(
                {k: getattr(data, k) for k in (f"A_{sfx}", f"B_{sfx}", f"C_{sfx}", f"{sfx}_group")}
            )
    if not data.held_still_paired:  # the default (paired) is not written
        arrays["held_still_paired"] = np.array(False)
    np.savez(path, **arrays)


# --- streams of any chain ------------------------------------------------------------------

#: A stream's column: its name (a chain's factor name), then one of the fields of either layout.
_STREAM_COLUMN = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)_(t[xyz]|q[wxyz]|r[0-2]c[0-3])$")
_STREAM_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def _csv_stream_layouts(header, path):
    """``{stream: layout}`` of a header, in order of first appearance; a ValueError names a
    stream whose columns are incomplete in both layouts."""
    found = {}
    for h in header:
        m = _STREAM_COLUMN.match(h)
        if m is not None:
            found.setdefault(m.group(1), set()).add(m.group(2))
    out = {}
    for name, fields in found.items():
        if fields.issuperset(_Q_FIELDS):
            out[name] = "quaternion"
        elif fields.issuperset(_M_FIELDS):
            out[name] = "matrix"
        else:
            layout = _Q_FIELDS if fields & {"tx", "ty", "tz", "qw", "qx", "qy", "qz"} else _M_FIELDS
            missing = [f"{name}_{f}" for f in layout if f not in fields]
            raise ValueError(
                f"Expected columns {name}_{{tx,ty,tz,qw,qx,qy,qz}} or {name}_r{{0..2}}c{{0..3}} "
                f"for stream {name!r} in {path.name!r}, missing {', '.join(missing)}"
            )
    return out


def stream_names(path) -> tuple:
    """The streams a file holds (CSV ``S_*`` columns, ``.npz`` arrays of shape (n, 4, 4)),
    without reading the measurements; in the file's order."""
    path = _existing(path)
    if path.suffix.lower() == ".csv":
        return tuple(_csv_stream_layouts(read_csv_table(path)[0], path))
    return tuple(k for k, a in _read_npz(path).items() if _is_transforms(a))


def _select(available, streams, path):
    """The streams asked for (all where None), or a ValueError naming those missing."""
    if streams is None:
        return list(available)
    missing = [s for s in streams if s not in available]
    if missing:
        raise ValueError(
            f"Expected stream{'s' if len(missing) > 1 else ''} {', '.join(missing)} in "
            f"{path.name!r} (CSV columns {missing[0]}_tx ... {missing[0]}_qz or .npz array "
            f"{missing[0]!r}), got {', '.join(available) or 'none'}"
        )
    return list(dict.fromkeys(streams))


def _existing(path):
    path = Path(path)
    if not path.exists():
        raise ValueError(f"Expected `path` to be an existing file, got {str(path)!r}")
    if path.suffix.lower() not in (".csv", ".npz"):
        raise ValueError(f"Expected `path` to end in .csv or .npz, got {path.name!r}")
    return path


def load_streams(path, streams=None):
    """The named streams of a chain's data set (:class:`relax.chain.ChainData`).

    CSV: one row per measurement, for each stream S the columns ``S_tx, S_ty, S_tz, S_qw, S_qx,
    S_qy, S_qz`` (metres, unit quaternion scalar first) or ``S_r{0..2}c{0..3}`` (the top three
    rows of the 4x4, row-major); other columns are ignored, a ``group`` column is checked as in
    :func:`load_csv` and its held-still rows are read as measurements like the others.
    ``.npz``: every array of shape (n, 4, 4) is a stream of that name.

    Parameters
    ----------
    path : str or Path
    streams : sequence of str, optional
        The streams to read (a chain's :attr:`~relax.chain.Chain.streams`); default all.

    Returns
    -------
    relax.chain.ChainData

    Raises
    ------
    ValueError
        Naming the file, and the column and row or the stream: a stream asked for and absent,
        incomplete columns, a cell that is not a finite number, a quaternion that is not of unit
        norm, streams of different lengths, a transform that is not one.
    """

    path = _existing(path)
    if path.suffix.lower() == ".npz":
        arrays = _read_npz(path)
        names = _select([k for k, a in arrays.items() if _is_transforms(a)], streams, path)
        for k in names:
            if arrays[k].shape[0] == 0:
                raise ValueError(f"Expected at least one measurement in `{k}` of {path.name!r}")
        _npz_precision(arrays, names)
        return ChainData({k: arrays[k] for k in names}, name=path.stem)
    header, rows = read_csv_table(path)
    if not rows:
        raise ValueError(f"Expected at least one measurement row in {path.name!r}, got none")
    layouts = _csv_stream_layouts(header, path)
    if not layouts:
        raise ValueError(
            f"Expected columns S_tx, S_ty, S_tz, S_qw, S_qx, S_qy, S_qz (or S_r{{0..2}}c{{0..3}}) "
            f"for each stream S in {path.name!r}, got none (columns: {', '.join(header[:8])})"
        )
    names = _select(layouts, streams, path)
    col = {h: k for k, h in enumerate(header)}
    if "group" in col:
        for r, row in enumerate(rows, 2):
            if len(row) == len(header):
                _parse_group(row[col["group"]], r)
    fields = {s: _Q_FIELDS if layouts[s] == "quaternion" else _M_FIELDS for s in names}
    cells = [f"{s}_{f}" for s in names for f in fields[s]]
    values, digits = _read_cells(rows, header, col, cells, path, finite=True)
    out, start = {}, 0
    for s in names:
        stop = start + len(fields[s])
        out[s] = _cell_transforms(values[:, start:stop], layouts[s], s, digits[s], path)
        start = stop
    return ChainData(out, name=path.stem, metadata={"layouts": {s: layouts[s] for s in names}})


def save_streams(data, path, layout="quaternion", overwrite=False) -> Path:
    """Write a :class:`relax.chain.ChainData` as CSV (``S_*`` columns, ``layout`` 'quaternion'
    or 'matrix', at full precision) or ``.npz`` (one array per stream), by the suffix of
    ``path``; refuses to overwrite an existing file unless ``overwrite``. :func:`load_streams`
    reads it back (CSV: to rounding of the quaternions, about 1e-16)."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise ValueError(f"Refusing to overwrite existing file {str(path)!r} (pass overwrite=True)")
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".npz"):
        raise ValueError(f"Expected `path` to end in .csv or .npz, got {path.name!r}")
    if layout not in ("quaternion", "matrix"):
        raise ValueError(f"Expected `layout` to be 'quaternion' or 'matrix', got {layout!r}")
    bad = [s for s in data.streams if _STREAM_NAME.match(s) is None]
    if bad:
        raise ValueError(
            f"Expected stream names of a letter then letters, digits or '_', got {bad[0]!r}"
        )
    if suffix == ".npz":
        np.savez(path, **data.streams)
        return path
    fields = _Q_FIELDS if layout == "quaternion" else _M_FIELDS
    parts = []
    for T in data.streams.values():
        if layout == "quaternion":
            parts += [T[:, :3, 3], quaternion_from_matrix(T[:, :3, :3])]
        else:
            parts.append(T[:, :3, :].reshape(len(T), 12))
    table = np.concatenate(parts, axis=1)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([f"{s}_{f}" for s in data.streams for f in fields])
        for row in table:
            w.writerow([repr(float(x)) for x in row])
    return path


# --- NAO (Ma et al. 2018) ---------------------------------------------------------------

#: The NAO data shipped with the package (copied from the source repository, GPL-3.0).
NAO_DIR = Path(__file__).resolve().parent.parent / "studies" / "data" / "nao_ma2018"


def _cells(obj):
    return np.stack([np.asarray(c, dtype=float) for c in np.asarray(obj, dtype=object).ravel()])


def load_nao(directory=None) -> CalibrationData:
    """Load the NAO humanoid data of Ma et al. (2018).

    ``A = headTf`` (head in torso), ``B = tagTf`` (tag in head camera), ``C =
    handTf`` (hand in torso), 298 joint measurements; the hand-eye (A-fixed)
    group is the ``fixA`` file (three groups with the head held still) and the
    C-fixed group the ``fixC`` file (three groups with the hand held still).

    The 298 joint triples are the ``fixA`` rows followed by the ``fixC`` rows
    (the source repository calls that file the combination of the two), so
    they are not independent of the held-still groups.

    Parameters
    ----------
    directory : path, optional
        Folder holding ``transform_ABC_unified*.mat``; default the bundled copy.

    References
    ----------
    Q. Ma, Z. Goh, S. Ruan, G. S. Chirikjian, "Probabilistic approaches to the
    AXB=YCZ calibration problem in multi-robot systems", Autonomous Robots 42,
    2018. https://doi.org/10.1007/s10514-018-9744-8
    """
    from scipy.io import loadmat

    d = Path(directory) if directory is not None else NAO_DIR
    main = d / "transform_ABC_unified.mat"
    fix = d / "transform_ABC_unified_fixA.mat"
    fix_c = d / "transform_ABC_unified_fixC.mat"
    for p in (main, fix, fix_c):
        if not p.exists():
            raise ValueError(f"Expected the NAO file {str(p)!r}, which does not exist")
    m = loadmat(os.fspath(main))
    A, B, C = (_cells(m[k]) for k in ("headTf", "tagTf", "handTf"))
    A_he, B_he, C_he, he_group = _nao_groups(loadmat(os.fspath(fix)), "1")
    A_fc, B_fc, C_fc, fc_group = _nao_groups(loadmat(os.fspath(fix_c)), "2")
    # The files store rotations to about 5e-7; projecting them onto SO(3) is
    # expected for this data set, so the loader does it without a warning.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReorthonormalisedWarning)
        return CalibrationData(
            A,
            B,
            C,
            A_he,
            B_he,
            C_he,
            he_group,
            name="nao_ma2018",
            metadata={
                "source": "Ma et al. 2018, ruansp/axbycz_calibration (GPL-3.0)",
                "reorthonormalised": True,
            },
            A_fc=A_fc,
            B_fc=B_fc,
            C_fc=C_fc,
            fc_group=fc_group,
        )


def _nao_groups(f, tag):
    """A, B, C and group ids of a held-still file.

    The file holds cell arrays ``headTf<tag>`` etc., one cell per group.
    """
    cells = {
        k: np.asarray(f[f"{k}{tag}"], dtype=object).ravel() for k in ("headTf", "tagTf", "handTf")
    }
    A, B, C = (np.concatenate([_cells(g) for g in cells[k]]) for k in ("headTf", "tagTf", "handTf"))
    group = np.concatenate(
        [np.full(np.asarray(g, dtype=object).size, k) for k, g in enumerate(cells["headTf"])]
    )
    return A, B, C, group
