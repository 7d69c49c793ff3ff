"""Broken input files into the CLI: one clean line on stderr, a non-zero exit, never a traceback."""

import contextlib
import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from relax.io import save
from studies.cli import main
from studies.simulate import simulate

ROOT = Path(__file__).resolve().parents[2]


def run_main(*argv):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def good_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "good.csv"
    save(simulate(8, 6, rng=0).data, path)
    return path


def lines_of(path):
    return Path(path).read_text().splitlines()


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text) if isinstance(text, str) else p.write_bytes(text)
    return p


def edit_cell(text, row, column, value):
    rows = [r.split(",") for r in text.splitlines()]
    k = rows[0].index(column)
    rows[row][k] = value
    return "\n".join(",".join(r) for r in rows) + "\n"


def assert_clean_error(rc, err, pattern=None):
    assert rc != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("axbycz: error: ") and "Traceback" not in err
    if pattern:
        assert pattern in lines[0], lines[0]


def csv_cases(good):
    text = Path(good).read_text()
    header = text.splitlines()[0]
    return {
        "empty": ("", "empty file"),
        "header only": (header + "\n", "at least one measurement row"),
        "wrong columns": ("group,a,b,c\njoint,1,2,3\n", "Expected CSV columns"),
        "truncated row": (text[: len(text) // 2].rsplit(",", 3)[0] + "\n", "fields in row"),
        "not a number": (edit_cell(text, 2, "B_tx", "abc"), "Expected a number for `B_tx`"),
        "NaN": (edit_cell(text, 3, "A_qx", "nan"), "A_q"),
        "infinite translation": (edit_cell(text, 2, "C_ty", "inf"), "finite"),
        "huge translation": (edit_cell(text, 1, "A_tz", "1e300"), "translations in metres"),
        "non-unit quaternion": (edit_cell(text, 2, "B_qw", "3.0"), "unit quaternions"),
        "bad group": (edit_cell(text, 1, "group", "sideways"), "`group`"),
        "only hand-eye rows": (
            "\n".join([header] + [ln for ln in text.splitlines()[1:] if ln.startswith("hand_eye")])
            + "\n",
            "at least one 'joint'",
        ),
    }


@pytest.mark.parametrize(
    "case",
    [
        "empty",
        "header only",
        "wrong columns",
        "truncated row",
        "not a number",
        "NaN",
        "infinite translation",
        "huge translation",
        "non-unit quaternion",
        "bad group",
        "only hand-eye rows",
    ],
)
@pytest.mark.parametrize("command", ["calibrate", "check"])
def test_broken_csv(tmp_path, good_csv, case, command):
    text, pattern = csv_cases(good_csv)[case]
    rc, _, err = run_main(command, str(write(tmp_path, "bad.csv", text)))
    assert_clean_error(rc, err, pattern)
    assert rc == 2


def matrix_csv(tmp_path, R):
    header = "group," + ",".join(f"{m}_r{i}c{j}" for m in "ABC" for i in range(3) for j in range(4))
    rows = []
    for _ in range(4):
        T = np.c_[R, [0.1, 0.2, 0.3]]
        rows.append("joint," + ",".join(repr(float(v)) for v in np.tile(T.ravel(), 3)))
    return write(tmp_path, "matrix.csv", "\n".join([header] + rows) + "\n")


@pytest.mark.parametrize(
    "R, pattern",
    [
        (np.diag([1.0, 1.0, 2.0]), "orthonormal"),
        (np.diag([1.0, 1.0, -1.0]), "det +1"),
        (np.ones((3, 3)), "orthonormal"),
    ],
)
def test_non_rotation_matrices(tmp_path, R, pattern):
    rc, _, err = run_main("calibrate", str(matrix_csv(tmp_path, R)))
    assert_clean_error(rc, err, pattern)


def test_npz_files(tmp_path):
    I4 = np.eye(4)
    cases = {
        "mismatched counts": (
            dict(A=np.tile(I4, (5, 1, 1)), B=np.tile(I4, (4, 1, 1)), C=np.tile(I4, (5, 1, 1))),
            "to match the others",
        ),
        "missing C": (dict(A=np.tile(I4, (5, 1, 1)), B=np.tile(I4, (5, 1, 1))), "missing C"),
        "wrong shape": (
            dict(A=np.zeros((5, 3, 4)), B=np.zeros((5, 3, 4)), C=np.zeros((5, 3, 4))),
            "shape (n, 4, 4)",
        ),
        "bad bottom row": (
            dict(A=np.tile(2 * I4, (5, 1, 1)), B=np.tile(I4, (5, 1, 1)), C=np.tile(I4, (5, 1, 1))),
            "bottom row",
        ),
    }
    for name, (arrays, pattern) in cases.items():
        p = tmp_path / f"{name.replace(' ', '_')}.npz"
        np.savez(p, **arrays)
        rc, _, err = run_main("calibrate", str(p))
        assert_clean_error(rc, err, pattern)
    good = tmp_path / "good.npz"
    np.savez(good, A=np.tile(I4, (5, 1, 1)), B=np.tile(I4, (5, 1, 1)), C=np.tile(I4, (5, 1, 1)))
    trunc = write(tmp_path, "trunc.npz", good.read_bytes()[:120])
    assert_clean_error(*run_main("calibrate", str(trunc))[::2], "readable .npz")


@pytest.mark.parametrize(
    "name, content, pattern",
    [
        ("garbage.csv", b"\x89PNG\r\n\x1a\n\x00\x00binary", "codec"),
        ("data.txt", "a,b\n", ".csv or .npz"),
        ("missing.csv", None, "existing file"),
    ],
)
def test_other_bad_paths(tmp_path, name, content, pattern):
    p = tmp_path / name if content is None else write(tmp_path, name, content)
    rc, _, err = run_main("calibrate", str(p))
    assert_clean_error(rc, err, pattern)


def test_degenerate_file_gives_the_diagnostic(tmp_path):
    """A data set whose operation robot never rotates: the CLI names what cannot be determined."""
    from relax import CalibrationData
    from relax.residuals import predict_B
    from relax.se3 import exp_se3, make_transform
    from studies.simulate import PAPER_TRUTH

    rng = np.random.default_rng(0)
    n = 12
    A = exp_se3(rng.normal(size=(n, 6)))
    C = make_transform(np.broadcast_to(np.eye(3), (n, 3, 3)), rng.normal(size=(n, 3)))
    A_he = np.repeat(A[:1], 8, axis=0)
    # not rotating in the hand-eye group either (its rows are measurements too)
    C_he = make_transform(np.broadcast_to(np.eye(3), (8, 3, 3)), rng.normal(size=(8, 3)))
    data = CalibrationData(
        A, predict_B(A, C, *PAPER_TRUTH), C, A_he, predict_B(A_he, C_he, *PAPER_TRUTH), C_he
    )
    p = tmp_path / "still.csv"
    save(data, p)
    rc, _, err = run_main("calibrate", str(p))
    assert_clean_error(rc, err, "Z's translation is not determined")


def test_subprocess_one_line_and_exit_status(tmp_path, good_csv):
    bad = write(tmp_path, "bad.csv", csv_cases(good_csv)["truncated row"][0])
    proc = subprocess.run(
        [sys.executable, "-m", "studies.cli", "calibrate", str(bad)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert_clean_error(proc.returncode, proc.stderr, "fields in row")


def test_inconsistent_file_exits_non_zero_unless_accepted(tmp_path):
    from relax import CalibrationData
    from relax.se3 import inverse_transform

    d = simulate(30, 20, rng=1).data
    inv = CalibrationData(
        d.A, inverse_transform(d.B), d.C, d.A_he, inverse_transform(d.B_he), d.C_he
    )
    p = tmp_path / "inverted_b.csv"
    save(inv, p)
    rc, out, err = run_main("calibrate", str(p))
    assert rc == 3 and out == ""  # the "inconsistent" verdict's code (README "Exit codes")
    assert_clean_error(rc, err, "inconsistent data")
    assert "RMS residuals" in err and "deg" in err and "mm" in err
    rc, out, err = run_main(
        "calibrate", str(p), "--no-refine"
    )  # the initializer's answer is judged too
    assert rc == 3 and out == "" and "inconsistent data" in err
    rc, out, err = run_main("calibrate", str(p), "--accept-inconsistent")
    assert rc == 0 and "X =" in out and "WARNING: INCONSISTENT DATA" in err
    assert "verdict: inconsistent" in out
    # and `check` names the convention that fits, with the same verdict and exit code
    rc, out, _ = run_main("check", str(p))
    assert rc == 3 and "fit much better with inverted B" in out and "verdict: inconsistent" in out


def test_check_reports_millimetres_and_passes_good_data(tmp_path, good_csv):
    rc, out, _ = run_main("check", str(good_csv))
    assert rc == 0 and "verdict: ok" in out
    # the same file against an expected noise twenty times below the simulated one (Table 2)
    rc, out, _ = run_main("check", str(good_csv), "--noise-B", "0.01,0.01")
    assert rc == 3 and "times what the given noise explains" in out
    rc, _, err = run_main("check", str(good_csv), "--noise-B", "0.5")
    assert_clean_error(rc, err, "ROT_DEG,TRANS_MM")
    d = simulate(20, 10, rng=2).data
    from relax import CalibrationData

    def mm(T):
        T = T.copy()
        T[:, :3, 3] *= 1e3
        return T

    p = tmp_path / "mm.csv"
    save(CalibrationData(mm(d.A), mm(d.B), mm(d.C), mm(d.A_he), mm(d.B_he), mm(d.C_he)), p)
    rc, out, _ = run_main("check", str(p))
    assert rc == 3 and "translations of A look like millimetres" in out


def _mutate(text, data):
    """Random edits of a valid file: delete, duplicate or overwrite spans, cut it short."""
    ops = data.draw(
        st.lists(st.sampled_from(["delete", "insert", "cut", "replace"]), min_size=1, max_size=4)
    )
    for op in ops:
        if not text:
            break
        i = data.draw(st.integers(0, len(text) - 1))
        j = data.draw(st.integers(i, min(len(text), i + 40)))
        if op == "delete":
            text = text[:i] + text[j:]
        elif op == "insert":
            text = (
                text[:i]
                + data.draw(st.text(alphabet=",.-+e0123456789\nnaif", max_size=12))
                + text[i:]
            )
        elif op == "cut":
            text = text[:i]
        else:
            text = (
                text[:i]
                + data.draw(st.sampled_from(["nan", "1e308", "-", ",", "", "0", "inf", "x"]))
                + text[j:]
            )
    return text


def _fuzz(tmp_path_factory, good_csv, data):
    text = _mutate(Path(good_csv).read_text(), data)
    p = tmp_path_factory.mktemp("fuzz") / "f.csv"
    p.write_text(text)
    rc, _, err = run_main("calibrate", str(p))
    if rc in (2, 4):  # bad input, or motions that cannot determine X, Y, Z
        assert_clean_error(rc, err)
    else:
        assert rc in (0, 3)  # a verdict: ok or warning, inconsistent (README "Exit codes")
        assert "Traceback" not in err


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_fuzzed_csv_never_crashes(tmp_path_factory, good_csv, data):
    _fuzz(tmp_path_factory, good_csv, data)


@pytest.mark.slow
@settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_fuzzed_csv_never_crashes_long(tmp_path_factory, good_csv, data):
    _fuzz(tmp_path_factory, good_csv, data)
