"""``axbycz convert``: each input kind round trips to the canonical CSV / npz, exactly to the
input's precision; units, frame conventions, held-still groups; one-line errors.

The input files are written here with numpy and scipy (``savetxt``, ``savemat``, scipy's
``Rotation`` for the quaternions), and the expected rotations of rounded files come from scipy's
polar decomposition and quaternion normalisation, not from the code under test.
"""

import warnings

import numpy as np
import pytest
from scipy.io import savemat
from scipy.linalg import polar
from scipy.spatial.transform import Rotation

from relax.errors import ReorthonormalisedWarning
from relax.io import load
from relax.se3 import exp_se3
from studies.cli import main

N = 7


@pytest.fixture
def truth():
    rng = np.random.default_rng(11)
    T = exp_se3(rng.standard_normal((3, N, 6)))
    return dict(zip("ABC", T))


def _rounded(x, digits):
    """``x`` as a file printed with ``digits`` significant digits reads it back."""
    return np.array([float(f"{v:.{digits}g}") for v in np.ravel(x)]).reshape(np.shape(x))


def _write_matrices(path, T, digits):
    np.savetxt(path, T.reshape(-1, 4), fmt=f"%.{digits}g")


def _write_mat(layout):
    def write(path, T, digits):
        T = _rounded(T, digits)
        if layout == "4x4xn":
            value = np.moveaxis(T, 0, 2)
        elif layout == "nx4x4":
            value = T
        else:  # a 1 x n cell array of 4x4 matrices
            value = np.empty((1, len(T)), dtype=object)
            for i, M in enumerate(T):
                value[0, i] = M
        savemat(path, {"T": value})

    return write


def _write_poses(order, header=False):
    def write(path, T, digits):
        q = Rotation.from_matrix(T[:, :3, :3]).as_quat()  # x, y, z, w
        if order == "wxyz":
            q = q[:, [3, 0, 1, 2]]
        rows = np.hstack([T[:, :3, 3], q])
        head = ""
        if header:
            # as `rostopic echo -p` writes a PoseStamped topic: time first, named fields
            rows = np.hstack([np.arange(len(T))[:, None] * 1e9, rows])
            p, o = "field.pose.position.", "field.pose.orientation."
            names = [p + a for a in "xyz"] + [o + c for c in order]
            head = ",".join(["%time"] + names)
        np.savetxt(path, rows, fmt=f"%.{digits}g", delimiter=",", header=head, comments="")

    return write


KINDS = {
    "matrices": (".txt", _write_matrices, []),
    "mat 4x4xn": (".mat", _write_mat("4x4xn"), ["--mat-key", "T"]),
    "mat nx4x4": (".mat", _write_mat("nx4x4"), ["--mat-key", "T"]),
    "mat cells": (".mat", _write_mat("cell"), []),
    "poses xyzw": (".csv", _write_poses("xyzw"), ["--quat-order", "xyzw"]),
    "poses wxyz": (".csv", _write_poses("wxyz"), ["--quat-order", "wxyz"]),
    "ROS poses": (".csv", _write_poses("wxyz", header=True), []),  # the header decides
}


def _convert(tmp_path, kind, truth, digits, out="data.csv", extra=()):
    suffix, write, opts = KINDS[kind]
    args = ["convert"]
    for m, T in truth.items():
        path = tmp_path / f"{m}{suffix}"
        write(path, T, digits)
        args += [f"--{m}", str(path)]
    assert main(args + opts + ["--out", str(tmp_path / out), *extra]) == 0
    return load(tmp_path / out)


def _projected(T, digits, kind):
    """What a file of ``T`` printed to ``digits`` digits holds, made exact by scipy."""
    out = np.array(T, dtype=float)
    if kind.startswith(("poses", "ROS")):
        q = _rounded(Rotation.from_matrix(T[:, :3, :3]).as_quat(), digits)
        out[:, :3, :3] = Rotation.from_quat(q).as_matrix()  # normalises
    else:
        out[:, :3, :3] = [polar(R)[0] for R in _rounded(T[:, :3, :3], digits)]
    out[:, :3, 3] = _rounded(T[:, :3, 3], digits)
    return out


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("out", ["data.csv", "data.npz"])
def test_full_precision_round_trip_is_exact(tmp_path, truth, kind, out, capsys):
    data = _convert(tmp_path, kind, truth, 17, out)
    for m, T in truth.items():
        np.testing.assert_allclose(getattr(data, m), T, rtol=0, atol=1e-12)
    assert not data.has_hand_eye
    assert f"wrote {tmp_path / out}: {N} joint" in capsys.readouterr().out


@pytest.mark.parametrize("kind", KINDS)
def test_eight_digit_file_gives_the_rounded_input_projected(tmp_path, truth, kind):
    with warnings.catch_warnings():
        # convert projects the rotations itself: the data set it builds has nothing to repair
        warnings.simplefilter("error", ReorthonormalisedWarning)
        data = _convert(tmp_path, kind, truth, 8)
    for m, T in truth.items():
        expected = _projected(T, 8, kind)
        assert np.abs(expected - T).max() > 1e-10  # the rounding is visible at this tolerance
        np.testing.assert_allclose(getattr(data, m), expected, rtol=0, atol=1e-12)


def test_millimetres_and_inverted_files(tmp_path, truth):
    files = dict(truth)
    files["B"] = np.linalg.inv(truth["B"])  # the tracker reports tool -> tracker
    mm = {m: T.copy() for m, T in files.items()}
    for T in mm.values():
        T[:, :3, 3] *= 1000.0
    args = ["convert"]
    for m, T in mm.items():
        np.savetxt(tmp_path / f"{m}.txt", T.reshape(-1, 4), fmt="%.17g")
        args += [f"--{m}", str(tmp_path / f"{m}.txt")]
    out = tmp_path / "d.npz"
    assert main(args + ["--units", "mm", "--invert", "B", "--out", str(out)]) == 0
    data = load(out)
    for m, T in truth.items():
        np.testing.assert_allclose(getattr(data, m), T, rtol=0, atol=1e-12)


def test_joint_and_hand_eye_groups_built_by_appending(tmp_path, truth, capsys):
    rng = np.random.default_rng(4)
    out = tmp_path / "set.csv"
    _convert(tmp_path, "matrices", truth, 17, out.name)
    still = []
    for k in range(2):  # two recordings with the navigation robot held still
        he = dict(zip("ABC", exp_se3(rng.standard_normal((3, 5, 6)))))
        he["A"][:] = he["A"][0]
        still.append(he)
        args = ["convert"]
        for m, T in he.items():
            np.savetxt(tmp_path / f"he{k}{m}.txt", T.reshape(-1, 4), fmt="%.17g")
            args += [f"--{m}", str(tmp_path / f"he{k}{m}.txt")]
        assert main(args + ["--group", "hand_eye", "--append", "--out", str(out)]) == 0
    data = load(out)
    assert data.n == N and data.he_group.tolist() == [0] * 5 + [1] * 5
    for m in "ABC":
        np.testing.assert_allclose(getattr(data, m), truth[m], rtol=0, atol=1e-12)
        expected = np.concatenate([s[m] for s in still])
        np.testing.assert_allclose(getattr(data, f"{m}_he"), expected, rtol=0, atol=1e-12)
    assert "298" not in capsys.readouterr().out


def test_nao_files_convert_to_load_nao(tmp_path, capsys):
    """The shipped NAO .mat files (cells; the held-still file nests one cell per still pose)."""
    from relax.io import NAO_DIR, load_nao

    out = tmp_path / "nao.npz"
    main_file = str(NAO_DIR / "transform_ABC_unified.mat")
    keys = "A=headTf,B=tagTf,C=handTf"
    args = [f"--{m}" for m in "ABC"]
    assert main(["convert", *sum(([a, main_file] for a in args), []), "--mat-key", keys,
                 "--out", str(out)]) == 0  # fmt: skip
    fix = str(NAO_DIR / "transform_ABC_unified_fixA.mat")
    assert main(["convert", *sum(([a, fix] for a in args), []), "--mat-key",
                 keys.replace("Tf", "Tf1"), "--group", "hand_eye", "--append",
                 "--out", str(out)]) == 0  # fmt: skip
    data, nao = load(out), load_nao()
    assert data.he_group.tolist() == nao.he_group.tolist()
    for key in ("A", "B", "C", "A_he", "B_he", "C_he"):
        np.testing.assert_allclose(getattr(data, key), getattr(nao, key), rtol=0, atol=1e-12)


def _three(tmp_path, A, B, C, suffix=".txt"):
    args = []
    for m, T in zip("ABC", (A, B, C)):
        path = tmp_path / f"{m}{suffix}"
        if suffix == ".txt":
            np.savetxt(path, np.reshape(T, (-1, 4)), fmt="%.17g")
        else:
            savemat(path, T)
        args += [f"--{m}", str(path)]
    return args


def _error(args, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("axbycz: error: ") and err.count("\n") == 1
    return err


def test_bad_files_give_one_line_naming_file_and_matrix(tmp_path, truth, capsys):
    A, B, C = truth.values()
    out = ["--out", str(tmp_path / "d.csv")]
    args = _three(tmp_path, A, B, C)
    np.savetxt(tmp_path / "A.txt", A.reshape(-1, 4)[:-1], fmt="%.17g")
    assert "multiple of 4 rows" in _error(["convert", *args, *out], capsys)
    assert "got 27" in _error(["convert", *args, *out], capsys)
    bad = A.copy()
    bad[2, 3] = [0, 0, 1, 0]
    np.savetxt(tmp_path / "A.txt", bad.reshape(-1, 4), fmt="%.17g")
    err = _error(["convert", *args, *out], capsys)
    assert "bottom row of matrix 2" in err and "line 12" in err and "0 0 1 0" in err
    np.savetxt(tmp_path / "A.txt", A[:-1].reshape(-1, 4), fmt="%.17g")
    err = _error(["convert", *args, *out], capsys)
    assert "same number of transforms" in err and f"{N - 1} in A" in err and f"{N} in B" in err
    bad = C.copy()
    bad[4, :3, :3] *= 1.01
    np.savetxt(tmp_path / "A.txt", A.reshape(-1, 4), fmt="%.17g")
    np.savetxt(tmp_path / "C.txt", bad.reshape(-1, 4), fmt="%.17g")
    err = _error(["convert", *args, *out], capsys)
    assert "matrix 4 is not one" in err and "'C.txt'" in err
    assert not (tmp_path / "d.csv").exists()


def test_unknown_mat_key_lists_the_keys(tmp_path, truth, capsys):
    mats = [{"headTf": T, "extra": np.zeros(3)} for T in truth.values()]
    args = _three(tmp_path, *mats, suffix=".mat")
    out = ["--out", str(tmp_path / "d.csv")]
    err = _error(["convert", *args, "--mat-key", "handTf", *out], capsys)
    assert "one of extra, headTf" in err and "got 'handTf'" in err
    err = _error(["convert", *args, *out], capsys)
    assert "holds 2 variables: extra, headTf" in err
    assert main(["convert", *args, "--mat-key", "headTf", *out]) == 0


def test_nothing_is_overwritten_without_force(tmp_path, truth, capsys):
    args = _three(tmp_path, *truth.values())
    out = tmp_path / "d.csv"
    out.write_text("mine\n")
    assert "Refusing to overwrite" in _error(["convert", *args, "--out", str(out)], capsys)
    assert out.read_text() == "mine\n"
    pose_file = tmp_path / "A_poses.csv"  # an input a .csv --out could name
    _write_poses("xyzw")(pose_file, truth["A"], 17)
    same = ["--A", str(pose_file), *args[2:], "--out", str(pose_file), "--force"]
    assert "differ from the input" in _error(["convert", *same], capsys)
    assert main(["convert", *args, "--out", str(out), "--force"]) == 0
    assert load(out).n == N


def test_group_errors(tmp_path, truth, capsys):
    args = _three(tmp_path, *truth.values())
    out = ["--out", str(tmp_path / "d.csv")]
    assert "Expected `group`" in _error(["convert", *args, "--group", "still", *out], capsys)
    err = _error(["convert", *args, "--group", "hand_eye", *out], capsys)
    assert "joint measurements before the held-still group" in err
    err = _error(["convert", *args, "--group", "hand_eye", "--append", *out], capsys)
    assert "existing data set with --append" in err
    assert "--invert" in _error(["convert", *args, "--invert", "X", *out], capsys)
