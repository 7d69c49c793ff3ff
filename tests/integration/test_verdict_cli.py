"""One verdict through the command line: exit codes, `check --json`, marked outputs, one figure."""

import contextlib
import io
import json
import re

import numpy as np
import pytest

from relax import CalibrationData
from relax.io import save
from relax.se3 import inverse_transform
from studies.cli import main
from studies.simulate import simulate


def run_main(*argv):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = simulate(30, 0, rng=1).data
    root = tmp_path_factory.mktemp("verdict")
    clean = save(d, root / "clean.csv")
    inverted = save(CalibrationData(d.A, inverse_transform(d.B), d.C), root / "inverted_b.csv")
    return clean, inverted


def test_check_json_is_one_object_with_the_verdict(files):
    clean, inverted = files
    rc, out, _ = run_main("check", clean, "--json")
    rep = json.loads(out)
    assert rc == 0 and rep["verdict"] == "ok"
    # The repair search (axbycz repair's hypotheses) finds nothing to change in a clean file...
    assert rep["repair"]["verdict"] == "nothing to repair" and rep["repair"]["changes"] == []
    assert isinstance(rep["findings"], list) and rep["reasons"] == []
    rc, out, _ = run_main("check", inverted, "--json")
    rep = json.loads(out)
    assert rc == 3 and rep["verdict"] == "inconsistent"
    whats = [f["what"] for f in rep["findings"]]
    assert "consistency" in whats and "convention" in whats
    # ... and names the planted mistake in the inverted one.
    assert rep["repair"]["changes"] == ["B inverted (the file held the inverse transforms)"]


def test_check_reads_once_per_message_and_names_no_missing_option(files):
    _, inverted = files
    rc, out, _ = run_main("check", inverted)
    lines = [line.strip() for line in out.splitlines()]
    assert rc == 3 and len(lines) == len(set(lines))
    assert "max_nfev" not in out and "axbycz check" not in out  # no advice to run itself
    assert lines[-1].startswith("verdict: inconsistent")


def _rms(text):
    return set(re.findall(r"RMS(?: residuals)? ([\d.]+) deg, ([\d.]+) mm", text))


def test_one_rms_figure_per_quantity_in_check_and_calibrate(files):
    clean, inverted = files
    _, check_out, _ = run_main("check", inverted)
    rc, out, err = run_main("calibrate", inverted, "--accept-inconsistent")
    assert rc == 0
    figures = _rms(check_out) | _rms(out) | _rms(err)
    assert len(figures) == 1, figures  # one estimate, one RMS figure wherever it is printed
    _, check_out, _ = run_main("check", clean)
    _, out, _ = run_main("calibrate", clean)
    assert len(_rms(check_out) | _rms(out)) == 1


def test_accepted_inconsistent_exports_are_marked(files, tmp_path):
    _, inverted = files
    paths = [tmp_path / f"cell.{ext}" for ext in ("json", "yaml", "urdf")]
    args = [a for p in paths for a in ("--export", p)]
    rc, out, err = run_main("calibrate", inverted, *args)
    assert rc == 3 and not any(p.exists() for p in paths)  # refused: nothing written
    rc, out, err = run_main("calibrate", inverted, "--accept-inconsistent", "--json", *args)
    assert rc == 0 and json.loads(out)["verdict"] == "inconsistent"
    assert json.loads(paths[0].read_text())["verdict"] == "inconsistent"
    yaml_text = paths[1].read_text()
    assert 'verdict: "inconsistent"' in yaml_text and "# VERDICT: INCONSISTENT" in yaml_text
    urdf = paths[2].read_text()
    assert "<!-- VERDICT: INCONSISTENT" in urdf
    import xml.etree.ElementTree as ET

    ET.fromstring(urdf.split("?>", 1)[1])  # the comment keeps the file well-formed XML


def test_clean_exports_say_ok(files, tmp_path):
    clean, _ = files
    path = tmp_path / "cell.json"
    rc, _, _ = run_main("calibrate", clean, "--export", path)
    assert rc == 0 and json.loads(path.read_text())["verdict"] == "ok"


def test_posterior_and_plot_judge_alike(files, tmp_path):
    _, inverted = files
    rc, out, err = run_main("posterior", inverted, "--max-steps", "100")
    assert rc == 3 and out == "" and "inconsistent data" in err
    image = tmp_path / "cell.png"
    rc, _, err = run_main("plot", inverted, "--out", image)
    assert rc == 3 and not image.exists()
    rc, out, _ = run_main("plot", inverted, "--out", image, "--accept-inconsistent")
    assert rc == 0 and image.exists() and "verdict: inconsistent" in out


def test_undetermined_exits_4(files, tmp_path):
    clean, _ = files
    from relax.io import load

    two = save(load(clean).subset(np.arange(2)), tmp_path / "two.csv")
    rc, _, err = run_main("calibrate", two)
    assert rc == 4 and err.startswith("axbycz: error:")
    rc, out, _ = run_main("check", two, "--json")
    assert rc == 4 and json.loads(out)["verdict"] == "undetermined"


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_check_shows_a_progress_bar_on_a_terminal_only(files, monkeypatch):
    from relax.quality import CHECK_STEPS
    from studies.commands._common import progress_bar

    clean, _ = files
    monkeypatch.setattr(progress_bar, "DELAY_S", 0.0)  # as if each step took over 2 s
    err = _Terminal()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        assert main(["check", str(clean)]) == 0
    assert f"{CHECK_STEPS}/{CHECK_STEPS}" in err.getvalue() and "check" in err.getvalue()
    rc, _, piped = run_main("check", clean)  # not a terminal: nothing on stderr
    assert rc == 0 and piped == ""


def test_validate_and_plan_after_judge_alike(files, tmp_path):
    """``validate`` and ``plan --after`` judge the fit of the data as ``calibrate`` does: exit 3
    and nothing on stdout for inconsistent data, or, with ``--accept-inconsistent``, the verdict
    in the JSON and the printed line; clean data say ok."""
    clean, inverted = files
    rc, out, err = run_main("validate", inverted, "--splits", "2")
    assert rc == 3 and out == "" and "inconsistent data" in err
    rc, out, _ = run_main("validate", inverted, "--splits", "2", "--accept-inconsistent", "--json")
    res = json.loads(out)
    assert rc == 0 and res["verdict"] == "inconsistent" and res["reasons"]
    assert res["validation"]["split_verdicts"] == ["inconsistent"] * 2
    rc, out, _ = run_main("validate", clean, "--splits", "2")
    assert rc == 0 and "verdict: ok" in out.splitlines() and "validation verdict: " in out
    pool = tmp_path / "pool.csv"
    assert run_main("candidates", "--restricted", "30,150", "--n", "30", "--out", pool)[0] == 0
    plan = ("plan", pool, "--n", "3", "--random", "3", "--after")
    rc, out, err = run_main(*plan, inverted)
    assert rc == 3 and out == "" and "inconsistent data" in err
    rc, out, _ = run_main(*plan, inverted, "--accept-inconsistent", "--json")
    assert rc == 0 and json.loads(out)["verdict"] == "inconsistent"
    rc, out, _ = run_main(*plan, clean)
    assert rc == 0 and f"{clean}: verdict: ok" in out


def test_convergence_advice_names_only_what_the_user_has(files, tmp_path):
    """A refiner stopped at its cap: from Python the warning names `max_nfev`, which
    ``calibrate`` honours (with ``robust=`` too: capped it warns, uncapped it does not); the
    command line, which has no such option, prints advice it can follow instead."""
    import subprocess
    import sys
    import warnings

    from relax import calibrate
    from relax.errors import ConvergenceWarning
    from relax.io import load

    data = load(files[0])
    for robust in (None, "huber"):
        with pytest.warns(ConvergenceWarning, match=r"larger `max_nfev` \(now 2;"):
            calibrate(data, robust=robust, max_nfev=2)
        with warnings.catch_warnings():
            warnings.simplefilter("error", ConvergenceWarning)
            calibrate(data, robust=robust, max_nfev=200)
    # The CLI's own run, its refiner capped at 2 evaluations from inside (no option can).
    script = (
        "import functools, importlib, sys; from relax.refiner import refine; "
        "c = importlib.import_module('relax.calibrate'); "  # the module, not relax.calibrate
        "c._refine = functools.partial(refine, max_nfev=2); "
        "from studies.cli import main; "
        f"sys.exit(main(['calibrate', {str(files[0])!r}]))"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "axbycz: warning: The refiner stopped before converging" in done.stderr
    assert "max_nfev" not in done.stderr + done.stdout
    assert "check the data with `axbycz check`" in done.stderr
