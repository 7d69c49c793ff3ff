"""The chains study: its simulator and bound against independent code, OpenCV's mapping on
noise-free data, a small run of the study, and (slow) the ML at the bound on every chain."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import relax
from relax.chain import Chain, ChainData
from relax.noise import NoiseModel
from relax.registry import auto_plan
from studies.catalog import chains
from studies.chain_sim import (
    ROBOT,
    SENSOR,
    bound_traces,
    chain_bound,
    draw_chain,
    squared_errors,
    stream_scales,
)
from studies.commands.study import discover
from studies.peers import opencv
from uncertainty.laplace import cramer_rao_bound

OTHER_CHAINS = [c for c in chains.CHAINS if c != chains.DEFAULT]


def test_the_study_is_found_by_the_cli():
    found, broken = discover()
    assert "chains" in found and "chains" not in broken


@pytest.mark.parametrize("equation", chains.CHAINS)
def test_a_draw_closes_its_chain_and_noise_lands_on_every_stream(equation):
    d = draw_chain(equation, 12, 0.0, np.random.default_rng(0))
    assert all(np.array_equal(d.streams[s], d.clean[s]) for s in d.chain.streams)
    noisy = draw_chain(equation, 12, 1.0, np.random.default_rng(0))
    for s in d.chain.streams:
        assert not np.array_equal(noisy.streams[s], noisy.clean[s])
    # the linear closed form is exact on the noise-free draw: the chain closes with the truth
    if equation != chains.DEFAULT and equation != "A X B Y = Z C W D":
        est = relax.calibrate(d.streams, chain=equation, init="linear", refine=False)
        err = squared_errors(est.unknowns, d.truth, d.chain.unknowns)
        assert max(max(v) for v in err.values()) < 1e-18


def test_scales_follow_the_roles():
    s = stream_scales("A X = Y B", 2.0)
    assert s["A"] == (2 * SENSOR[0], 2 * SENSOR[1]) and s["B"] == (2 * ROBOT[0], 2 * ROBOT[1])
    assert set(stream_scales("A X B Y = Z C W D")) == set("ABCD")


def test_the_bound_of_the_dual_robot_chain_equals_uncertaintys():
    # an independent implementation: uncertainty.laplace's Fisher information of A X B = Y C Z
    d = draw_chain("A X B = Y C Z", 20, 1.0, np.random.default_rng(1))
    ours = chain_bound(d.chain, d.truth_stack, d.clean, d.scales)
    noise = NoiseModel(B=d.scales["B"], A=d.scales["A"], C=d.scales["C"])
    ref = cramer_rao_bound(d.clean["A"], d.clean["C"], d.truth_stack, noise)
    np.testing.assert_allclose(ours, ref, rtol=1e-7, atol=1e-12 * np.abs(ref).max())
    traces = bound_traces(ours, "XYZ")
    assert traces["X"][0] == pytest.approx(np.trace(ref[:3, :3]))


@pytest.mark.parametrize("equation", ["A X B = Y", "A X = Y B"])
def test_opencv_mapping_is_exact_on_noise_free_data(equation):
    pytest.importorskip("cv2")
    d = draw_chain(equation, 15, 0.0, np.random.default_rng(2))
    for method in opencv.METHODS:
        est = opencv.solve(equation, d.streams, method)
        err = squared_errors(est, d.truth, list(est))
        assert max(max(v) for v in err.values()) < 1e-18, method
    assert not opencv.applies("A X = X B", "opencv-park")
    with pytest.raises(ValueError, match="`method`"):
        opencv.solve("A X = X B", d.streams, "opencv-park")


def test_a_small_run_writes_the_table(tmp_path):
    pytest.importorskip("cv2")
    grid = {"sizes": (20,), "noise_levels": (1.0,), "trials": 2}
    out = chains.run(
        tmp_path,
        grid=grid,
        progress=False,
        scenarios=("A X B = Y", "A X = X B"),
        methods=("ours", "linear", "opencv-park"),
    )
    s = pd.read_csv(tmp_path / "chains.csv", keep_default_na=False, na_values=[""])
    assert out["failed"] == 0
    # OpenCV on the chains it solves only; calibrateHandEye gives X alone
    assert set(s[s["chain"] == "A X = X B"]["method"]) == {"ours", "linear"}
    park = s[(s["chain"] == "A X B = Y") & (s["method"] == "opencv-park")].iloc[0]
    assert np.isfinite(park["X_rotation_ratio"]) and not np.isfinite(park["Y_rotation_ratio"])
    ours = s[s["method"] == "ours"]
    # auto's first initializer of each chain (shah / park where registered, else linear)
    first = {
        eq: auto_plan(ChainData({k: np.tile(np.eye(4), (20, 1, 1)) for k in c.streams}), c)[0][0]
        for eq, c in ((eq, Chain.parse(eq)) for eq in ("A X B = Y", "A X = X B"))
    }
    assert dict(zip(ours["chain"], ours["init"])) == {eq: f.name for eq, f in first.items()}
    assert (ours["trials"] == 2).all()
    assert np.isfinite(ours[["X_rotation_ratio", "X_translation_ratio"]].to_numpy()).all()
    if chains._chain_certificate() is None:
        assert set(s["cert_tight_pct"]) == {"n/a"}
    else:
        assert set(s[s["method"] != "ours"]["cert_tight_pct"]) == {"n/a"}
    assert (tmp_path / "chains.png").exists()


def test_unknown_methods_and_chains_are_named():
    with pytest.raises(ValueError, match="`methods` among .* got 'foo'"):
        chains.study(methods=("ours", "foo"))
    with pytest.raises(ValueError, match="`scenarios` among .* got 'A X = Y'"):
        chains.study(scenarios=("A X = Y",))


def _ratios(table, method):
    s = chains.summarize(table)
    row = s[s["method"] == method].iloc[0]
    return np.array([row[c] for c in s.columns if c.endswith("_ratio") and np.isfinite(row[c])])


def test_ml_with_known_noise_is_near_the_bound_on_robot_world_hand_eye(tmp_path):
    # 24 sets: one set's squared error over its bound has sd about sqrt(2/3) per part, so the
    # mean of 24 lies within 0.55-1.6 of an efficient estimator's 1 with wide margin; the
    # linear closed form on the same data is worse in X's rotation
    st = chains.study(
        grid={"sizes": (30,), "noise_levels": (1.0,), "trials": 24},
        scenarios=("A X B = Y",),
        methods=("ours-known-noise", "linear"),
    )
    from studies.runner import run_study

    table = run_study(st, tmp_path, progress=False)
    r = _ratios(table, "ours-known-noise")
    assert len(r) == 4 and np.all((r > 0.55) & (r < 1.6)), r
    s = chains.summarize(table).set_index("method")
    assert s.loc["linear", "X_rotation_ratio"] > s.loc["ours-known-noise", "X_rotation_ratio"]


@pytest.mark.slow
@pytest.mark.parametrize("equation", chains.CHAINS)
def test_ml_at_the_bound_on_every_chain(tmp_path, equation):
    # 100 sets at n = 30: the ratio's standard error is about 0.08-0.1 per part
    st = chains.study(
        grid={"sizes": (30,), "noise_levels": (1.0,), "trials": 100},
        scenarios=(equation,),
        methods=("ours-known-noise",),
    )
    from studies.runner import run_study

    r = _ratios(run_study(st, tmp_path, progress=False), "ours-known-noise")
    assert np.all((r > 0.75) & (r < 1.3)), r


def test_the_dual_robot_studies_list_only_that_chains_initializers():
    # the registry also holds `linear` (any chain but A X B = Y C Z, called with a `chain`): a
    # study of the dual-robot chain that listed it gained rows of TypeErrors (real) or stopped
    # (efficiency), so its tables no longer regenerated unchanged
    import inspect

    from relax.registry import initializers
    from studies.catalog import _trials, efficiency, scramble

    names = _trials.dual_robot_initializers()
    assert "linear" in initializers() and "linear" not in names
    assert {"dq", "sdp", "wu"} <= set(names)
    for name in names:
        params = inspect.signature(initializers()[name].function).parameters
        assert "chain" not in params or params["chain"].default is not inspect.Parameter.empty
    assert not any(m.startswith("linear") for m in _trials.methods())
    assert "linear" not in scramble.methods()
    assert "dual_robot_initializers" in inspect.getsource(efficiency.run)


@pytest.mark.slow
def test_a_dual_robot_study_regenerates_its_committed_table(tmp_path):
    # the chain kernel now computes A X B = Y C Z's residuals: the paper-fig4-5 table (600 rows,
    # ML and two-stage refinements) must come out as committed, bit for bit but for times
    from studies.catalog import paper_fig4_5
    from studies.runner import TIMING_COLUMNS

    paper_fig4_5.run(tmp_path, progress=False)
    ref = pd.read_csv(
        Path(__file__).resolve().parents[3] / "studies/results/paper-fig4-5/table.csv"
    )
    new = pd.read_csv(tmp_path / "table.csv")
    cols = [c for c in ref.columns if c not in TIMING_COLUMNS]
    assert list(new.columns) == list(ref.columns) and len(new) == len(ref) == 600
    pd.testing.assert_frame_equal(new[cols], ref[cols], check_exact=True)
