"""relax.formats: MATLAB layouts and cells, pose headers, group labels, adding held-still sets.

The command's round trips over every input kind are in tests/integration/test_convert_cli.py.
"""

import numpy as np
import pytest
from scipy.io import savemat

from relax.formats import add_measurements, parse_group, read_mat, read_transforms, read_triple
from relax.se3 import exp_se3


@pytest.fixture
def stack():
    return exp_se3(np.random.default_rng(2).standard_normal((4, 6)))


def test_four_by_four_by_four_reads_both_layouts(tmp_path, stack):
    """n = 4 makes 4x4xn and nx4x4 the same shape; the bottom rows tell them apart."""
    savemat(tmp_path / "m.mat", {"matlab": np.moveaxis(stack, 0, 2), "numpy": stack})
    for key in ("matlab", "numpy"):
        T, group = read_mat(tmp_path / "m.mat", "A", key)
        np.testing.assert_array_equal(T, stack)
        assert group is None


def test_nested_cells_number_the_still_poses(tmp_path):
    rng = np.random.default_rng(3)
    groups = [exp_se3(rng.standard_normal((k, 6))) for k in (2, 3)]
    outer = np.empty((1, 2), dtype=object)
    for k, g in enumerate(groups):
        inner = np.empty((1, len(g)), dtype=object)
        for i, M in enumerate(g):
            inner[0, i] = M
        outer[0, k] = inner
    savemat(tmp_path / "g.mat", {"T": outer})
    s = read_transforms(tmp_path / "g.mat", "B")
    np.testing.assert_allclose(s.T, np.concatenate(groups), rtol=0, atol=1e-15)
    assert s.group.tolist() == [0, 0, 1, 1, 1] and s.source == "g.mat"


def test_mat_shape_and_version_errors(tmp_path):
    savemat(tmp_path / "bad.mat", {"T": np.zeros((3, 4, 5))})
    with pytest.raises(ValueError, match=r"4x4xn or nx4x4 array, got shape \(3, 4, 5\)"):
        read_mat(tmp_path / "bad.mat", "A")
    (tmp_path / "junk.mat").write_bytes(b"not a mat file at all" * 10)
    with pytest.raises(ValueError, match="readable .mat file for `A`"):
        read_mat(tmp_path / "junk.mat", "A")


def test_pose_header_names_the_columns(tmp_path, stack):
    from relax.quaternion import quaternion_from_matrix

    q = quaternion_from_matrix(stack[:, :3, :3])
    rows = np.hstack([q[:, [2, 0]], stack[:, :3, 3], q[:, [3, 1]]])  # scrambled column order
    path = tmp_path / "p.csv"
    np.savetxt(path, rows, delimiter=",", fmt="%.17g", header="qy,qw,x,y,z,qz,qx", comments="")
    np.testing.assert_allclose(read_transforms(path, "C").T, stack, rtol=0, atol=1e-14)
    # numpy's default header is a comment ("# ..."): naming the quaternion columns, it decides
    rows = np.hstack([stack[:, :3, 3], q])
    np.savetxt(path, rows, fmt="%.17g", header="x y z qw qx qy qz")
    assert path.read_text().startswith("# x y z qw")
    np.testing.assert_allclose(read_transforms(path, "C").T, stack, rtol=0, atol=1e-14)
    path.write_text("x,y,z,qw,qx,qy\n0,0,0,1,0,0\n")
    with pytest.raises(
        ValueError, match=r"one column for qz \(orientation_z, .*\) .* got no column among x, y, z"
    ):
        read_transforms(path, "C")
    path.write_text("0 0 0 0.5 0 0 0\n")
    with pytest.raises(ValueError, match="unit quaternions in `C` file 'p.csv', got norm 0.5"):
        read_transforms(path, "C")


def test_text_errors_name_the_line(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("# robot 1\n1 0 0 0\n0 1 0 0\n0 0 1 oops\n0 0 0 1\n")
    with pytest.raises(ValueError, match="got 'oops' on line 4"):
        read_transforms(path, "A")
    path.write_text("1 0 0\n")
    with pytest.raises(ValueError, match="got 3 on line 1"):
        read_transforms(path, "A")
    with pytest.raises(ValueError, match="`units` to be one of m, mm, got 'cm'"):
        read_transforms(path, "A", units="cm")


@pytest.mark.parametrize(
    "label, expected",
    [("joint", (None, None)), ("hand_eye", ("A", None)), ("fixed_A:2", ("A", 2)),
     ("fixed_C:0", ("C", 0)), ("fixed_B", ("B", None))],
)  # fmt: skip
def test_group_labels(label, expected):
    assert parse_group(label) == expected


def test_adding_groups_numbers_still_poses(tmp_path):
    rng = np.random.default_rng(8)
    paths = {}
    for m in "ABC":
        paths[m] = tmp_path / f"{m}.txt"
        np.savetxt(paths[m], exp_se3(rng.standard_normal((3, 6))).reshape(-1, 4), fmt="%.17g")
    s = read_triple(paths)
    data = add_measurements(None, s, name="x")
    data = add_measurements(data, s, "joint")
    assert data.n == 6 and data.name == "x"
    data = add_measurements(data, s, "fixed_C:4")
    data = add_measurements(data, s, "fixed_C")
    assert data.fc_group.tolist() == [4] * 3 + [5] * 3
    np.testing.assert_array_equal(data.A_fc[3:], s["A"].T)
    assert not data.has_hand_eye
