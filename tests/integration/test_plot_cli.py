"""``axbycz plot``: writes an image, reports what it shows, refuses bad input and overwriting."""

import json
import re

import matplotlib.image as mpimg
import numpy as np
import pytest

from studies.cli import main


@pytest.fixture(scope="module")
def datafile(tmp_path_factory):
    path = tmp_path_factory.mktemp("plot") / "sim.npz"
    assert main(["simulate", "--out", str(path), "--n", "30", "--seed", "4", "--gaussian"]) == 0
    return path


def _one_line_error(capsys, argv, match):
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("axbycz: error:") and match in err[0], err


def _origins(text):
    """Frame name -> origin (mm) from the command's description line."""
    line = next(ln for ln in text.splitlines() if ln.startswith("frames at configuration"))
    found = re.findall(r"(B1|B2|F1|E|F2|T) \(([-\d.]+), ([-\d.]+), ([-\d.]+)\)", line)
    return {k: np.array([float(v) for v in xyz]) for k, *xyz in found}


def test_plot_writes_the_cell_and_says_what_it_shows(datafile, tmp_path, capsys):
    capsys.readouterr()
    assert main(["calibrate", str(datafile), "--json"]) == 0
    Y = np.array(json.loads(capsys.readouterr().out)["Y"])
    out = tmp_path / "cell.png"
    assert main(["plot", str(datafile), "--out", str(out), "--dpi", "50"]) == 0
    text = capsys.readouterr().out
    img = mpimg.imread(out)
    assert img.shape[:2] == (int(7.5 * 50), int(8.5 * 50))  # the figure's size at 50 dpi
    assert img[..., :3].std() > 0.05  # drawn on, not blank
    origins = _origins(text)
    assert set(origins) == {"B1", "B2", "F1", "E", "F2", "T"}
    # {B2} is where the calibration (a separate command) puts the operation robot's base
    np.testing.assert_allclose(origins["B2"], Y[:3, 3] * 1e3, atol=0.06)
    np.testing.assert_allclose(origins["B1"], 0, atol=0.06)
    # nothing is overwritten without --force; with it, it is
    before = out.read_bytes()
    _one_line_error(capsys, ["plot", str(datafile), "--out", str(out)], "overwrite")
    assert out.read_bytes() == before
    argv = ["plot", str(datafile), "--out", str(out), "--dpi", "40", "--force"]
    assert main(argv + ["--configuration", "5"]) == 0
    assert "frames at configuration 5" in capsys.readouterr().out
    assert mpimg.imread(out).shape[:2] == (300, 340)


def test_plot_with_a_target_draws_its_ellipsoid(datafile, tmp_path, capsys):
    out = tmp_path / "cell_target.png"
    argv = ["plot", str(datafile), "--out", str(out), "--target", "0,0,120", "--dpi", "40"]
    capsys.readouterr()
    assert main(argv + ["--frame", "T", "--seed", "2"]) == 0
    text = capsys.readouterr().out
    assert mpimg.imread(out).shape[:2] == (int(6.8 * 40), int(13.5 * 40))  # two panels
    m = re.search(
        r"semi-axes ([\d.]+), ([\d.]+), ([\d.]+) mm, budget's 95% radial bound ([\d.]+)", text
    )
    a1, a2, a3, radial = (float(v) for v in m.groups())
    assert a1 >= a2 >= a3 > 0 and 0 < radial <= a1


def test_plot_bad_input(datafile, tmp_path, capsys):
    out = str(tmp_path / "c.png")
    _one_line_error(capsys, ["plot", str(datafile), "--out", str(tmp_path / "c.txt")], "--out")
    _one_line_error(capsys, ["plot", str(datafile), "--out", str(tmp_path)], "--out")
    _one_line_error(capsys, ["plot", str(datafile), "--out", out, "--target", "1,2"], "--target")
    _one_line_error(
        capsys,
        ["plot", str(datafile), "--out", out, "--target", "1,2,3", "--frame", "Q"],
        "--frame",
    )
    _one_line_error(capsys, ["plot", str(datafile), "--out", out, "--frame", "T"], "--target")
    _one_line_error(
        capsys, ["plot", str(datafile), "--out", out, "--configuration", "30"], "--configuration"
    )
    _one_line_error(capsys, ["plot", str(datafile), "--out", out, "--dpi", "0"], "--dpi")
    _one_line_error(capsys, ["plot", str(tmp_path / "missing.csv"), "--out", out], "missing.csv")
    assert not (tmp_path / "c.png").exists()
