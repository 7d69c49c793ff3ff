"""Writing X, Y, Z where robots live: JSON, YAML and URDF files with named frames.

Each unknown is a transform between two frames of ``docs/conventions.md`` ("from {P} to {Q}"
is the pose of Q in P, so P is the parent and Q the child):

====  ============================  ==========================
name  parent                        child
====  ============================  ==========================
X     F1, navigation robot flange   E, tracker / camera
Y     B1, navigation robot base     B2, operation robot base
Z     F2, operation robot flange    T, tool / marker
====  ============================  ==========================

The six frames get readable default names (:data:`DEFAULT_FRAMES`), each replaceable by the
name the robots' own descriptions use. JSON and YAML hold, per transform, the parent and child
frame names, the translation (metres), the quaternion in the order the file states
(``quaternion_order``) and the 4x4 matrix; URDF holds the six links and three fixed joints
(``xyz`` and ``rpy``, URDF's roll-pitch-yaw about fixed x, y, z axes), a fragment to join to
the robots' descriptions (the flanges F1, F2 are links of those). Numbers are written at full
precision (``repr``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from .jsonio import dumps
from .quaternion import quaternion_from_matrix, quaternion_to_scalar_last

__all__ = [
    "DEFAULT_FRAMES",
    "TRANSFORMS",
    "FORMATS",
    "export_dict",
    "export_text",
    "write_export",
    "rpy_from_matrix",
    "parse_frames",
    "export_format",
]

#: Frame symbols of docs/conventions.md and their default names.
DEFAULT_FRAMES = {
    "B1": "nav_base",
    "F1": "nav_flange",
    "E": "tracker",
    "T": "tool",
    "B2": "op_base",
    "F2": "op_flange",
}
#: Each unknown as (parent, child) frame symbols.
TRANSFORMS = {"X": ("F1", "E"), "Y": ("B1", "B2"), "Z": ("F2", "T")}
#: File suffixes written, and the format of each.
FORMATS = {".json": "json", ".yaml": "yaml", ".yml": "yaml", ".urdf": "urdf"}
_QUAT_ORDERS = ("wxyz", "xyzw")
# Link names a URDF, a tf tree and YAML without quotes all accept.
_FRAME_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_./-]*$")


def parse_frames(text):
    """Frame names from ``"B1=world,F1=tool0"`` (symbols not named keep their defaults).

    Parameters
    ----------
    text : str or dict or None

    Returns
    -------
    dict
        All six symbols of :data:`DEFAULT_FRAMES` to names, distinct.
    """
    given = {}
    if isinstance(text, dict):
        given = dict(text)
    elif text:
        for part in str(text).split(","):
            key, sep, value = (s.strip() for s in part.partition("="))
            if not sep:
                raise ValueError(
                    f"Expected `frames` as SYMBOL=NAME pairs separated by commas, got {part!r}"
                )
            given[key] = value
    unknown = sorted(set(given) - set(DEFAULT_FRAMES))
    if unknown:
        raise ValueError(
            f"Expected `frames` symbols among {', '.join(DEFAULT_FRAMES)}, got {', '.join(unknown)}"
        )
    frames = {**DEFAULT_FRAMES, **given}
    for key, name in frames.items():
        if not isinstance(name, str) or not _FRAME_NAME.match(name):
            raise ValueError(
                f"Expected the frame name of {key} to be letters, digits, '_', '.', '/' or '-' "
                f"(not starting with a digit), got {name!r}"
            )
    if len(set(frames.values())) != len(frames):
        raise ValueError(f"Expected six distinct frame names, got {frames}")
    return frames


def _transforms(transforms):
    if hasattr(transforms, "transforms"):  # an Estimate
        transforms = transforms.transforms
    arrays = [np.asarray(T, dtype=float) for T in transforms]
    if len(arrays) != 3 or any(T.shape != (4, 4) for T in arrays):
        raise ValueError(
            f"Expected `transforms` to be X, Y, Z of shape (4, 4), got {[T.shape for T in arrays]}"
        )
    return dict(zip("XYZ", arrays))


def export_dict(transforms, frames=None, quaternion_order="wxyz", metadata=None) -> dict:
    """The JSON / YAML content: per transform, frames, translation, quaternion and matrix.

    Parameters
    ----------
    transforms : Estimate or sequence of three (4, 4) arrays
        X, Y, Z (metres).
    frames : dict or str, optional
        Frame names (:func:`parse_frames`).
    quaternion_order : {"wxyz", "xyzw"}
        Order of the quaternions written (``"xyzw"`` for ROS).
    metadata : dict, optional
        Further top-level entries (method, source, ``verdict`` and ``verdict_reasons`` of
        :func:`relax.quality.judge`; URDF writes the verdict as a comment).

    Returns
    -------
    dict
    """
    if quaternion_order not in _QUAT_ORDERS:
        raise ValueError(
            f"Expected `quaternion_order` to be one of {', '.join(_QUAT_ORDERS)}, "
            f"got {quaternion_order!r}"
        )
    frames = parse_frames(frames)
    out = {
        "equation": "A X B = Y C Z",
        "conventions": "docs/conventions.md: the transform from parent to child is the "
        "pose of child in parent",
        "units": {"translation": "m"},
        "quaternion_order": quaternion_order,
        **(metadata or {}),
        "transforms": {},
    }
    for key, T in _transforms(transforms).items():
        q = quaternion_from_matrix(T[:3, :3])
        if quaternion_order == "xyzw":
            q = quaternion_to_scalar_last(q)
        parent, child = TRANSFORMS[key]
        out["transforms"][key] = {
            "parent": frames[parent],
            "child": frames[child],
            "translation": T[:3, 3].tolist(),
            "quaternion": q.tolist(),
            "matrix": T.tolist(),
        }
    return out


def rpy_from_matrix(R):
    """URDF's roll, pitch, yaw of a rotation: ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

    Yaw is read first and roll and pitch from ``Rz(yaw)^T R``, whose entries are of full
    magnitude, so the angles reproduce R to rounding even at pitch = +-90 degrees.

    Parameters
    ----------
    R : array_like, shape (3, 3)

    Returns
    -------
    ndarray, shape (3,)
        Radians.
    """
    R = np.asarray(R, dtype=float)
    yaw = np.arctan2(R[1, 0], R[0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    M = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ R  # Ry(pitch) Rx(roll)
    pitch = np.arctan2(-M[2, 0], M[0, 0])
    roll = np.arctan2(-M[1, 2], M[1, 1])
    return np.array([roll, pitch, yaw])


def _yaml(value, indent=0):
    """A YAML block for nested dicts of strings, numbers and lists (flow style)."""
    pad = "  " * indent
    lines = []
    for key, v in value.items():
        if isinstance(v, dict):
            lines.append(f"{pad}{key}:")
            lines.append(_yaml(v, indent + 1))
        elif isinstance(v, list) and v and all(isinstance(x, list) for x in v):
            # a matrix: one row per line
            lines.append(f"{pad}{key}:")
            lines += [f"{pad}  - {_yaml_scalar(x)}" for x in v]
        else:
            lines.append(f"{pad}{key}: {_yaml_scalar(v)}")
    return "\n".join(lines)


def _yaml_scalar(v):
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml_scalar(x) for x in v) + "]"
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a YAML double-quoted scalar: never read as a bool
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    x = float(v)
    if np.isnan(x):
        return ".nan"
    if np.isinf(x):
        return ".inf" if x > 0 else "-.inf"
    return repr(x)


def _urdf(content, name):
    frames = dict.fromkeys(
        t[k] for t in content["transforms"].values() for k in ("parent", "child")
    )
    lines = [
        '<?xml version="1.0"?>',
        "<!-- axbycz calibration (A X B = Y C Z): X, Y, Z as fixed joints, parent to child, metres"
        " and radians (rpy: roll, pitch, yaw about the parent's fixed x, y, z axes). -->",
    ]
    if "verdict" in content:
        lines.append(f"<!-- {_verdict_comment(content)} -->")
    lines += [f'<robot name="{name}">']
    lines += [f'  <link name="{f}"/>' for f in frames]
    for key, t in content["transforms"].items():
        T = np.array(t["matrix"])
        xyz = " ".join(repr(float(v)) for v in T[:3, 3])
        rpy = " ".join(repr(float(v)) for v in rpy_from_matrix(T[:3, :3]))
        lines += [
            f'  <joint name="{key}_{t["parent"]}_to_{t["child"]}" type="fixed">',
            f'    <parent link="{t["parent"]}"/>',
            f'    <child link="{t["child"]}"/>',
            f'    <origin xyz="{xyz}" rpy="{rpy}"/>',
            "  </joint>",
        ]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def _verdict_comment(content):
    """The verdict as URDF comment text ("--" may not appear inside an XML comment)."""
    v = content["verdict"]
    text = f"verdict: {v}"
    if v in ("inconsistent", "undetermined"):
        text = f"VERDICT: {v.upper()}: this estimate does not explain the measurements"
    reasons = "; ".join(content.get("verdict_reasons", []))
    return (text + (f" ({reasons})" if reasons else "")).replace("--", "- -")


def export_text(transforms, fmt, frames=None, quaternion_order="wxyz", metadata=None) -> str:
    """The text of an export file in format ``fmt`` (``"json"``, ``"yaml"``, ``"urdf"``).

    Parameters are those of :func:`export_dict`; URDF has no quaternions and ignores
    ``quaternion_order``.
    """
    content = export_dict(transforms, frames, quaternion_order, metadata)
    if fmt == "json":
        return dumps(content, indent=2) + "\n"
    if fmt == "yaml":
        mark = f"# {_verdict_comment(content)}\n" if "verdict" in content else ""
        return "# axbycz calibration: A X B = Y C Z\n" + mark + _yaml(content) + "\n"
    if fmt == "urdf":
        return _urdf(content, "axbycz_calibration")
    raise ValueError(f"Expected `fmt` to be one of json, yaml, urdf, got {fmt!r}")


def write_export(
    transforms, path, frames=None, quaternion_order="wxyz", metadata=None, overwrite=False
) -> Path:
    """Write X, Y, Z to ``path``, the format chosen by its suffix (:data:`FORMATS`).

    Parameters
    ----------
    transforms : Estimate or sequence of three (4, 4) arrays
    path : path
        ``.json``, ``.yaml`` / ``.yml`` or ``.urdf``.
    frames, quaternion_order, metadata
        As for :func:`export_dict`.
    overwrite : bool
        Replace an existing file (refused otherwise).

    Returns
    -------
    Path
    """
    path = Path(path)
    fmt = export_format(path)
    if path.exists() and not overwrite:
        raise ValueError(f"Refusing to overwrite existing file {str(path)!r} (pass overwrite=True)")
    text = export_text(transforms, fmt, frames, quaternion_order, metadata)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def export_format(path):
    """The export format of a file name, by suffix."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(
            f"Expected the export file to end in {', '.join(FORMATS)}, got {Path(path).name!r}"
        )
    return FORMATS[suffix]
