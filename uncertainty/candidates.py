"""Candidate files and priors for experiment design (:mod:`uncertainty.design`).

A candidates file is the CSV of the measurement format (``docs/file-formats.md``) with the
``A_*`` and ``C_*`` columns only (quaternion or matrix layout), no B: configurations the robots
can reach, not yet measured. Any other column (joint angles, a label) is carried through
untouched, so a plan written back is the chosen rows of the file, exactly as they were.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from relax.io import read_csv_table
from relax.quaternion import matrix_from_quaternion, quaternion_from_matrix
from relax.se3 import make_transform

__all__ = ["Candidates", "load_candidates", "save_candidates", "load_prior"]

_Q = ("tx", "ty", "tz", "qw", "qx", "qy", "qz")
_M = tuple(f"r{i}c{j}" for i in range(3) for j in range(4))


@dataclass(frozen=True, eq=False)
class Candidates:
    """Configurations A, C (n, 4, 4) and the file's header and rows (strings), as read."""

    A: np.ndarray
    C: np.ndarray
    header: list
    rows: list

    def __len__(self):
        return len(self.A)

    def write(self, path, indices):
        """Write the rows ``indices`` (in that order) with the original header and text."""
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self.header)
            for i in indices:
                w.writerow(self.rows[int(i)])


def load_candidates(path) -> Candidates:
    """Read a candidates CSV (see the module docstring)."""
    path = Path(path)
    header, rows = read_csv_table(path)
    col = {h: k for k, h in enumerate(header)}
    if all(f"{m}_{f}" in col for m in "AC" for f in _Q):
        fields = _Q
    elif all(f"{m}_{f}" in col for m in "AC" for f in _M):
        fields = _M
    else:
        raise ValueError(
            f"Expected candidate columns {{A,C}}_{{tx,ty,tz,qw,qx,qy,qz}} or {{A,C}}_r{{0..2}}c"
            f"{{0..3}} in {path.name!r}, got {', '.join(header[:8])}"
        )
    if not rows:
        raise ValueError(f"Expected at least one candidate row in {path.name!r}, got none")
    mats = {}
    for m in "AC":
        v = np.empty((len(rows), len(fields)))
        for r, row in enumerate(rows):
            for k, f in enumerate(fields):
                cell = row[col[f"{m}_{f}"]].strip() if col[f"{m}_{f}"] < len(row) else ""
                try:
                    v[r, k] = float(cell)
                except ValueError:
                    raise ValueError(
                        f"Expected a number for `{m}_{f}` in row {r + 2} of {path.name!r}, "
                        f"got {cell!r}"
                    ) from None
        if fields is _Q:
            norm = np.linalg.norm(v[:, 3:], axis=1)
            if np.any(np.abs(norm - 1) > 1e-3):
                i = int(np.argmax(np.abs(norm - 1)))
                raise ValueError(
                    f"Expected unit quaternions in `{m}_q*`, got norm {norm[i]:.6g} in row "
                    f"{i + 2} of {path.name!r}"
                )
            mats[m] = make_transform(matrix_from_quaternion(v[:, 3:] / norm[:, None]), v[:, :3])
        else:
            bottom = np.broadcast_to([0.0, 0, 0, 1], (len(v), 1, 4))
            mats[m] = np.concatenate([v.reshape(-1, 3, 4), bottom], axis=1)
    return Candidates(mats["A"], mats["C"], header, rows)


def save_candidates(path, A, C, columns=None):
    """Write configurations A, C (n, 4, 4) as a candidates CSV, plus extra ``columns``.

    Parameters
    ----------
    path : str or Path
    A, C : ndarray, shape (n, 4, 4)
    columns : dict of name -> (n,) array, optional
        Carried as extra columns (for example joint angles, rad).
    """
    columns = columns or {}
    header = [f"{m}_{f}" for m in "AC" for f in _Q] + list(columns)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for i in range(len(A)):
            row = []
            for T in (A[i], C[i]):
                row += list(T[:3, 3]) + list(quaternion_from_matrix(T[:3, :3]))
            row += [columns[k][i] for k in columns]
            w.writerow([repr(float(x)) for x in row])


def load_prior(path, keys="XYZ"):
    """X, Y, Z (metres) from a JSON file with keys ``X``, ``Y``, ``Z`` (as ``calibrate --json``);
    another chain's unknowns with ``keys`` (``calibrate --chain --json``: one key per unknown).

    Each must be a rigid transform: shape (4, 4), rotation orthonormal to 1e-6 with det +1,
    bottom row (0, 0, 0, 1).
    """
    try:
        record = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"Expected `--prior` {str(path)!r} to be JSON, got: {exc}") from None
    if not isinstance(record, dict) or any(k not in record for k in keys):
        got = sorted(record) if isinstance(record, dict) else type(record).__name__
        raise ValueError(f"Expected `--prior` to have the keys {', '.join(keys)}, got {got}")
    out = []
    for k in keys:
        try:
            T = np.asarray(record[k], dtype=float)
        except (TypeError, ValueError):
            T = np.zeros(0)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(
                f"Expected `--prior` {k} to be a 4x4 rigid transform, got shape {T.shape}"
            )
        R = T[:3, :3]
        dev = float(np.abs(R.T @ R - np.eye(3)).max())
        if dev > 1e-6 or np.linalg.det(R) < 0 or np.abs(T[3] - [0, 0, 0, 1]).max() > 1e-12:
            raise ValueError(
                f"Expected `--prior` {k} to be a rigid transform (orthonormal rotation, det +1, "
                f"bottom row 0 0 0 1), got max |R^T R - I| = {dev:.3g}, det {np.linalg.det(R):.3g}"
            )
        out.append(T)
    return tuple(out)
