"""``axbycz candidates`` and ``axbycz plan`` end to end, and their bad-input lines."""

import json

import numpy as np
import pytest

from studies.cli import main
from studies.scenarios import EXPERIMENT_TRUTH


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("plan")
    assert (
        main(["candidates", "--restricted", "30,150", "--n", "80", "--out", str(d / "pool.csv")])
        == 0
    )
    prior = {k: T.tolist() for k, T in zip("XYZ", EXPERIMENT_TRUTH)}
    (d / "prior.json").write_text(json.dumps(prior))
    return d


def _plan(files, *extra):
    return ["plan", str(files / "pool.csv"), "--prior", str(files / "prior.json"), *extra]


def test_plan_json_and_plan_csv(files, capsys):
    capsys.readouterr()
    out = files / "plan.csv"
    argv = _plan(files, "--n", "10", "--noise-B", "0.1,0.25", "--random", "20", "--json")
    assert main([*argv, "--out", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert len(res["selected"]) == 10 and len(set(res["selected"])) == 10
    p, r = res["predicted"], res["random"]
    assert p["bound"] <= p["criterion"] and p["rounding_gap"] >= 0
    assert p["target_rms_mm"] < r["target_rms_mm"]
    rows = (files / "pool.csv").read_text().splitlines()
    chosen = out.read_text().splitlines()
    assert chosen[0] == rows[0] and chosen[1:] == [rows[1 + i] for i in res["selected"]]
    assert main([*argv, "--out", str(out)]) == 2  # not overwritten without --force


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--n", "81", "--noise-B", "0.1,0.25"], "between 1 and the 80 candidates"),
        (["--n", "5", "--noise-B", "0.1,0.25", "--frame", "W"], "`--frame`"),
        (["--n", "5"], "--noise-B"),
    ],
)
def test_bad_input_is_one_line_exit_2(files, capsys, extra, message):
    capsys.readouterr()
    assert main(_plan(files, *extra)) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("axbycz: error:") and message in err and "\n" not in err


def test_bad_prior_and_undetermined_pool(files, capsys, tmp_path):
    bad = {k: np.eye(4).tolist() for k in "XYZ"}
    bad["Y"][0][0] = 2.0
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    pool = files / "pool.csv"
    capsys.readouterr()
    argv = [
        "plan",
        str(pool),
        "--prior",
        str(tmp_path / "bad.json"),
        "--n",
        "3",
        "--noise-B",
        "0.1,0.25",
    ]
    assert main(argv) == 2
    assert "`--prior` Y to be a rigid transform" in capsys.readouterr().err
    one = tmp_path / "one.csv"
    one.write_text("\n".join(pool.read_text().splitlines()[:2]) + "\n")
    argv = [
        "plan",
        str(one),
        "--prior",
        str(files / "prior.json"),
        "--n",
        "1",
        "--noise-B",
        "0.1,0.25",
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "determine X, Y, Z" in err and "undetermined direction" in err


def test_plan_json_target_in_mm_as_given(files, capsys):
    """``target_mm`` is the target in the unit it came in; no metres key beside it."""
    for extra, want in (([], [0.0, 0.0, 150.0]), (["--target", "10,-20,150.1"], [10, -20, 150.1])):
        capsys.readouterr()
        argv = _plan(files, "--n", "4", "--noise-B", "0.1,0.25", "--random", "3", "--json")
        assert main([*argv, *extra]) == 0
        res = json.loads(capsys.readouterr().out)
        assert res["target_mm"] == want and "target_m" not in res
        assert all(0 <= i < 80 for i in res["selected"])  # 0-based rows of the 80 candidates


def test_plan_builtin_prior_on_builtin_robots(tmp_path, capsys):
    """``--prior builtin``: the simulated cell's X, Y, Z and noise, the same plan as spelt out."""
    from studies.scenarios import POLARIS_NOISE
    from studies.simulate import noise_model

    pool = tmp_path / "pool.csv"
    assert main(["candidates", "--robots", "puma560,panda", "--n", "60", "--out", str(pool)]) == 0
    capsys.readouterr()
    common = ["plan", str(pool), "--n", "6", "--random", "3", "--json"]
    assert main([*common, "--prior", "builtin"]) == 0
    builtin = json.loads(capsys.readouterr().out)
    noise = noise_model(POLARIS_NOISE)
    assert builtin["noise"] == json.loads(json.dumps(noise.to_dict()))
    (tmp_path / "prior.json").write_text(
        json.dumps({k: T.tolist() for k, T in zip("XYZ", EXPERIMENT_TRUTH)})
    )
    flags = []
    for k in "BAC":
        rot, trans = getattr(noise, k)
        flags += [f"--noise-{k}", f"{float(np.rad2deg(rot))!r},{float(1e3 * trans)!r}"]
    assert main([*common, "--prior", str(tmp_path / "prior.json"), *flags]) == 0
    spelt = json.loads(capsys.readouterr().out)
    assert builtin["selected"] == spelt["selected"]
    np.testing.assert_allclose(
        builtin["predicted"]["target_rms_mm"], spelt["predicted"]["target_rms_mm"], rtol=1e-9
    )
    # --noise-B with the built-in prior replaces its noise
    assert main([*common, "--prior", "builtin", "--noise-B", "0.1,0.25"]) == 0
    assert json.loads(capsys.readouterr().out)["noise"]["B"][1] == pytest.approx(0.25e-3)


def test_plan_says_what_it_needs(files, capsys):
    from studies.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command").choices["plan"]
    text = sub.format_help()
    assert "--prior builtin" in " ".join(text.split()) and "0-based" in text
    capsys.readouterr()
    assert main(["plan", str(files / "pool.csv"), "--n", "3"]) == 2
    err = capsys.readouterr().err
    assert "--prior builtin" in err and "\n" not in err.strip()


def test_plan_text_names_its_figures(files, capsys):
    """Every printed number says what it is: the criterion its meaning and unit, the comparison
    how many random subsets and which ratio (--help explains each criterion)."""
    from studies.cli import build_parser
    from uncertainty.design import CRITERIA

    sub = next(a for a in build_parser()._actions if a.dest == "command").choices["plan"]
    text = " ".join(sub.format_help().split())
    assert all(f"{k}: {v}" in text for k, v in CRITERIA.items())
    capsys.readouterr()
    assert main(_plan(files, "--n", "6", "--noise-B", "0.1,0.25", "--random", "3")) == 0
    out = capsys.readouterr().out
    assert "median of 3 random 6-pose subsets" in out and "tip RMS planned / random" in out
    assert f"criterion target ({CRITERIA['target']}):" in out
