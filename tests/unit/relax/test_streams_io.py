"""The streams of any chain in files: CSV ``S_*`` columns (both layouts) and ``.npz`` arrays."""

import numpy as np
import pytest

from relax.chain import ChainData
from relax.io import load, load_streams, save, save_streams, stream_names
from relax.se3 import exp_se3
from studies.simulate import Noise, simulate


def _streams(n=7, seed=0):
    rng = np.random.default_rng(seed)
    return ChainData({s: exp_se3(rng.normal(size=(n, 6))) for s in ("A", "B", "cam_1")})


@pytest.mark.parametrize(
    "suffix, layout", [(".csv", "quaternion"), (".csv", "matrix"), (".npz", "")]
)
def test_round_trip(tmp_path, suffix, layout):
    data = _streams()
    path = save_streams(data, tmp_path / f"s{suffix}", **({"layout": layout} if layout else {}))
    assert stream_names(path) == ("A", "B", "cam_1")
    back = load_streams(path)
    assert list(back.streams) == ["A", "B", "cam_1"] and back.n == 7
    for s in data.streams:
        np.testing.assert_allclose(back[s], data[s], atol=1e-14)
    only = load_streams(path, ["cam_1", "A"])
    assert list(only.streams) == ["cam_1", "A"]


def test_nothing_overwritten(tmp_path):
    path = save_streams(_streams(), tmp_path / "s.csv")
    before = path.read_bytes()
    with pytest.raises(ValueError, match="Refusing to overwrite"):
        save_streams(_streams(seed=1), path)
    assert path.read_bytes() == before
    save_streams(_streams(seed=1), path, overwrite=True)
    assert path.read_bytes() != before


def test_a_dual_robot_file_reads_as_its_measurements(tmp_path):
    # the same rows as CalibrationData.measurements(): joint, then the paired held-still rows
    sim = simulate(n=12, m=5, noise=Noise(), rng=1)
    for name in ("d.csv", "d.npz"):
        path = save(sim.data, tmp_path / name)
        ref = ChainData.from_calibration(load(path))
        if name.endswith(".npz"):  # the held-still arrays are streams of their own length
            assert set(stream_names(path)) >= {"A", "B", "C", "A_he"}
        got = load_streams(path, ["A", "B", "C"])
        for s in "ABC":
            np.testing.assert_allclose(got[s], ref[s][: got.n], atol=1e-14)
        if name.endswith(".csv"):
            assert got.n == ref.n


def _write(tmp_path, header, *rows):
    path = tmp_path / "bad.csv"
    path.write_text("\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n")
    return path


_Q = ["tx", "ty", "tz", "qw", "qx", "qy", "qz"]
_ROW = ["0.1", "0.2", "0.3", "1", "0", "0", "0"]


@pytest.mark.parametrize(
    "header, row, match",
    [
        (
            [f"A_{f}" for f in _Q] + ["B_tx", "B_ty", "B_tz", "B_qx", "B_qy", "B_qz"],
            _ROW + _ROW[:3] + _ROW[4:],
            "stream 'B' in 'bad.csv', missing B_qw",
        ),
        ([f"A_{f}" for f in _Q], _ROW[:2] + ["x"] + _ROW[3:], "number for `A_tz` in row 2"),
        (
            [f"A_{f}" for f in _Q],
            _ROW[:2] + ["nan"] + _ROW[3:],
            "finite number for `A_tz` in row 2",
        ),
        ([f"A_{f}" for f in _Q], _ROW[:3] + ["2"] + _ROW[4:], "unit quaternions in `A_q"),
        (["foo", "bar"], ["1", "2"], "for each stream S in 'bad.csv', got none"),
        ([f"A_{f}" for f in _Q], _ROW[:5], "Expected 7 fields in row 2"),
    ],
)
def test_bad_files_name_column_and_row(tmp_path, header, row, match):
    with pytest.raises(ValueError, match=match):
        load_streams(_write(tmp_path, header, row))


def test_missing_stream_and_bad_group(tmp_path):
    path = _write(tmp_path, [f"A_{f}" for f in _Q], _ROW)
    with pytest.raises(ValueError, match="Expected stream C in 'bad.csv'.*got A"):
        load_streams(path, ["A", "C"])
    path = _write(tmp_path, ["group"] + [f"A_{f}" for f in _Q], ["jiont"] + _ROW)
    with pytest.raises(ValueError, match="`group` in row 2"):
        load_streams(path)
    with pytest.raises(ValueError, match="existing file"):
        load_streams(tmp_path / "none.csv")


def test_npz_streams_of_different_lengths_are_named(tmp_path):
    np.savez(tmp_path / "x.npz", A=np.tile(np.eye(4), (3, 1, 1)), B=np.tile(np.eye(4), (2, 1, 1)))
    with pytest.raises(ValueError, match="3 measurements, got 2 in `streams\\['B'\\]`"):
        load_streams(tmp_path / "x.npz")
    assert load_streams(tmp_path / "x.npz", ["B"]).n == 2
