"""``axbycz calibrate --export``: the files hold the printed estimate, under the frames given."""

import json

import numpy as np
import pytest

from relax.io import save
from studies.cli import main
from studies.simulate import Noise, simulate

yaml = pytest.importorskip("yaml")
urdf = pytest.importorskip("pytransform3d.urdf")


@pytest.fixture
def sim_csv(tmp_path):
    sim = simulate(n=30, m=15, noise=Noise(), rng=7)
    return save(sim.data, tmp_path / "sim.csv"), sim


def test_exports_hold_the_estimate(tmp_path, sim_csv, capsys):
    path, sim = sim_csv
    files = [tmp_path / f"cell.{s}" for s in ("json", "yaml", "urdf")]
    frames = "B1=world,F1=nav_tool0,E=camera,T=marker,B2=op_base_link,F2=op_tool0"
    args = ["calibrate", str(path), "--json", "--frames", frames, "--quat-order", "xyzw"]
    assert main(args + sum((["--export", str(f)] for f in files), [])) == 0
    captured = capsys.readouterr()
    est = json.loads(captured.out)  # stdout stays one JSON object
    assert all(f"wrote {f}" in captured.err for f in files)
    XYZ = [np.array(est[k]) for k in "XYZ"]
    for T, truth in zip(XYZ, sim.truth):
        np.testing.assert_allclose(T, truth, atol=1e-9)
    content = yaml.safe_load(files[1].read_text())
    assert content == json.loads(files[0].read_text())
    assert content["quaternion_order"] == "xyzw" and content["method"] == "dq+ml"
    assert content["transforms"]["Y"]["parent"] == "world"
    tm = urdf.UrdfTransformManager()
    tm.load_urdf(files[2].read_text())
    pairs = (("nav_tool0", "camera"), ("world", "op_base_link"), ("op_tool0", "marker"))
    for (parent, child), T, key in zip(pairs, XYZ, "XYZ"):
        np.testing.assert_allclose(tm.get_transform(child, parent), T, rtol=0, atol=1e-9)
        np.testing.assert_allclose(content["transforms"][key]["matrix"], T, rtol=0, atol=1e-15)


def test_export_refused_before_calibrating(tmp_path, sim_csv, capsys):
    path, _ = sim_csv
    target = tmp_path / "cell.yaml"
    target.write_text("mine")
    assert main(["calibrate", str(path), "--export", str(target)]) == 2
    err = capsys.readouterr()
    assert "Refusing to overwrite" in err.err and err.out == ""  # nothing was calibrated
    assert target.read_text() == "mine"
    assert main(["calibrate", str(path), "--export", str(tmp_path / "c.txt")]) == 2
    assert ".json, .yaml, .yml, .urdf" in capsys.readouterr().err
    assert (
        main(["calibrate", str(path), "--export", str(tmp_path / "n.urdf"), "--frames", "Q=x"]) == 2
    )
    assert "symbols among B1" in capsys.readouterr().err
    assert main(["calibrate", str(path), "--export", str(target), "--force"]) == 0
    assert "transforms:" in target.read_text()
