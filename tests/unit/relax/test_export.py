"""relax.export: the JSON, YAML and URDF files load back to the same X, Y, Z.

Oracles independent of the writer: PyYAML parses the YAML, pytransform3d's URDF parser
(``UrdfTransformManager``) builds the joints' transforms, and pytransform3d's quaternion and
Euler-angle conversions check quaternions and roll-pitch-yaw.
"""

import json

import numpy as np
import pytest

from relax.export import DEFAULT_FRAMES, export_text, parse_frames, rpy_from_matrix, write_export
from relax.se3 import exp_se3

yaml = pytest.importorskip("yaml")
pr = pytest.importorskip("pytransform3d.rotations")
urdf = pytest.importorskip("pytransform3d.urdf")


def _rot(axis, angle):
    return pr.matrix_from_axis_angle(np.r_[axis, angle])


def _T(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


CASES = {
    "random": exp_se3(np.random.default_rng(0).standard_normal((3, 6))),
    # pitch +-90 degrees (gimbal lock) and a half turn: the hard cases of rpy and quaternions
    "edges": np.stack(
        [
            _T(_rot([0, 1, 0], np.pi / 2) @ _rot([1, 0, 0], 0.3), [0.1, 0, 0]),
            _T(_rot(np.array([1, 1, 0]) / np.sqrt(2), np.pi), [0, 0.2, 0]),
            _T(_rot([0, 1, 0], -np.pi / 2), [0, 0, -0.3]),
        ]
    ),
}


def _pose(entry, order):
    q = np.array(entry["quaternion"])
    if order == "xyzw":
        q = q[[3, 0, 1, 2]]
    T = np.eye(4)
    T[:3, :3] = pr.matrix_from_quaternion(q)  # pytransform3d: scalar first
    T[:3, 3] = entry["translation"]
    return T


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("order", ["wxyz", "xyzw"])
def test_json_and_yaml_load_back(tmp_path, case, order):
    XYZ = CASES[case]
    frames = {"B1": "world", "F2": "tool0", "T": "on"}  # "on" is a bool to YAML unless quoted
    for suffix in ("json", "yaml"):
        path = write_export(XYZ, tmp_path / f"c.{suffix}", frames, order, {"method": "dq+ml"})
        text = path.read_text()
        content = json.loads(text) if suffix == "json" else yaml.safe_load(text)
        assert content["quaternion_order"] == order and content["method"] == "dq+ml"
        names = {**DEFAULT_FRAMES, **frames}
        for key, (parent, child), T in zip("XYZ", (("F1", "E"), ("B1", "B2"), ("F2", "T")), XYZ):
            entry = content["transforms"][key]
            assert (entry["parent"], entry["child"]) == (names[parent], names[child])
            np.testing.assert_allclose(_pose(entry, order), T, rtol=0, atol=1e-9)
            np.testing.assert_allclose(np.array(entry["matrix"]), T, rtol=0, atol=1e-15)


@pytest.mark.parametrize("case", CASES)
def test_urdf_is_parsed_to_the_same_transforms(tmp_path, case):
    XYZ = CASES[case]
    path = write_export(XYZ, tmp_path / "cell.urdf", {"B1": "world"})
    tm = urdf.UrdfTransformManager()
    tm.load_urdf(path.read_text())
    pairs = (("nav_flange", "tracker"), ("world", "op_base"), ("op_flange", "tool"))
    for (parent, child), T in zip(pairs, XYZ):
        # pytransform3d's get_transform(a, b) maps frame a into frame b: child into parent
        np.testing.assert_allclose(tm.get_transform(child, parent), T, rtol=0, atol=1e-9)


def test_rpy_matches_pytransform3d():
    rng = np.random.default_rng(5)
    for R in [exp_se3(x)[:3, :3] for x in rng.standard_normal((20, 6))] + list(
        CASES["edges"][:, :3, :3]
    ):
        rpy = rpy_from_matrix(R)
        np.testing.assert_allclose(
            pr.matrix_from_euler(rpy, 0, 1, 2, extrinsic=True), R, rtol=0, atol=1e-12
        )


def test_frame_errors_and_no_overwrite(tmp_path):
    XYZ = CASES["random"]
    with pytest.raises(ValueError, match="symbols among B1, F1, E, T, B2, F2, got X1"):
        parse_frames("X1=world")
    with pytest.raises(ValueError, match="six distinct frame names"):
        parse_frames("B1=base,B2=base")
    with pytest.raises(ValueError, match="frame name of E .* got 'my camera'"):
        parse_frames({"E": "my camera"})
    with pytest.raises(ValueError, match="SYMBOL=NAME pairs"):
        parse_frames("world")
    with pytest.raises(ValueError, match=r"end in \.json, \.yaml, \.yml, \.urdf, got 'c.txt'"):
        write_export(XYZ, tmp_path / "c.txt")
    with pytest.raises(ValueError, match="`quaternion_order` to be one of wxyz, xyzw"):
        export_text(XYZ, "json", quaternion_order="xyz")
    path = tmp_path / "c.yaml"
    path.write_text("mine")
    with pytest.raises(ValueError, match="Refusing to overwrite"):
        write_export(XYZ, path)
    assert path.read_text() == "mine"
