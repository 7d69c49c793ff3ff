"""``axbycz study efficiency``: the trial rows, the ratio summary and the quick study end to end."""

import numpy as np
import pandas as pd

import studies.catalog.efficiency as eff
from relax.registry import initializers
from uncertainty.efficiency import PARTS, bound_parts


def test_trial_rows_cover_every_variant_with_the_bound(fixed_b_crb):
    rows = eff.trial(
        {"scenario": "fixed-b", "method": "dq", "size": 30, "noise": 1.0, "trial": 0},
        np.random.default_rng(0),
    )
    assert [r["variant"] for r in rows] == [f"dq{v}" for v in eff.VARIANTS]
    bound = bound_parts(fixed_b_crb)
    for r in rows:
        assert not r["failed"]
        assert np.allclose([r[f"{p}_bound"] for p in PARTS], bound)
        assert all(np.isfinite(r[f"{p}_sq"]) for p in PARTS)
    # the refinements from one start: ML beats the closed form on X's rotation by far here
    assert rows[1]["X_rotation_sq"] < rows[0]["X_rotation_sq"]


def test_summarize_ratio_and_standard_error():
    rng = np.random.default_rng(1)
    b = np.full(400, 2.0)
    e = 2.0 * rng.chisquare(3, 400) / 3  # an efficient estimator's squared errors: mean = bound
    cols = {f"{p}_sq": 3 * e for p in PARTS} | {f"{p}_bound": b for p in PARTS}
    table = pd.DataFrame(
        {
            "scenario": "s",
            "variant": "m",
            "size": 10,
            "noise": 1.0,
            "failed": False,
            "time_s": 0.1,
            **cols,
        }
    )
    s = eff.summarize(table).iloc[0]
    assert np.isclose(s["X_rotation_ratio"], 3 * e.mean() / 2.0)
    # delta-method standard error against the chi-square spread: sqrt(2/3) * ratio / sqrt(N)
    assert np.isclose(s["X_rotation_ratio_se"], np.sqrt(2 / 3) * 3 / np.sqrt(400), rtol=0.15)


def test_quick_study_end_to_end(tmp_path, monkeypatch):
    keep = {k: v for k, v in initializers().items() if k in ("dq", "kron")}
    monkeypatch.setattr(eff, "initializers", lambda: keep)
    out = eff.run(tmp_path, quick=True, progress=False)
    table = pd.read_csv(tmp_path / "efficiency.csv")
    assert (tmp_path / "efficiency.png").stat().st_size > 10000
    assert set(table["scenario"]) == {"fixed-b", "fixed-abc"}
    assert {"dq", "dq+ml", "dq+two-stage", "dq+frobenius", "dq+ml-known-noise"} <= set(
        table["variant"]
    )
    for p in PARTS:
        assert f"{p}_ratio" in table and f"{p}_ratio_se" in table
    ml = table[(table["variant"] == "dq+ml") & (table["scenario"] == "fixed-b")].iloc[0]
    # 12 trials: the ML refinement is within 4 of its standard errors of the bound (about +-0.95)
    assert all(abs(ml[f"{p}_ratio"] - 1) < 4 * np.sqrt(2 / 3) / np.sqrt(12) for p in PARTS)
    assert out["failed"] == 0 and out["figures"] == [str(tmp_path / "efficiency.png")]


def test_methods_run_gives_the_rows_of_a_full_run_and_keeps_the_others(tmp_path, monkeypatch):
    """``run(methods=...)`` on a folder with a table: the named initializer's rows equal those of
    a run of every method (each cell's seed depends only on the cell), the others are kept."""
    keep = {k: v for k, v in initializers().items() if k in ("dq", "kron")}
    monkeypatch.setattr(eff, "initializers", lambda: keep)
    monkeypatch.setattr(eff, "_scenario_grid", lambda quick: [(("fixed-b",), (30,), (1.0,), 3)])
    # The table is what this test is about; the figure is test_quick_study_end_to_end's.
    monkeypatch.setattr(eff, "_plot", lambda summary, path, command: str(path))
    eff.run(tmp_path / "all", progress=False)
    full = pd.read_csv(tmp_path / "all" / "efficiency.csv")
    part = tmp_path / "part"
    part.mkdir()
    stale = full.copy()
    stale.loc[stale["variant"].str.startswith("kron"), "X_rotation_ratio"] = -1.0
    stale.to_csv(part / "efficiency.csv", index=False)
    eff.run(part, progress=False, methods=("kron",))
    merged = pd.read_csv(part / "efficiency.csv")
    assert list(merged["variant"]) == list(full["variant"])
    num = [c for c in full.columns if c.endswith(("_ratio", "_ratio_se"))]
    assert np.allclose(merged[num].to_numpy(float), full[num].to_numpy(float), equal_nan=True)


def test_held_still_scenario_runs_the_group_methods_on_shared_noisy_rows():
    """``held-b``: the groups hold the very rows of the joint set (one noise draw), so ``fu``
    (which needs a C-fixed group) runs and its refinement reaches the bound's order."""
    rng = np.random.default_rng(3)
    sim = eff._held_design(80, 0)
    d = eff._held_noisy(sim.data, eff._HELD["held-b"], rng)
    assert d.n == 80 and np.array_equal(np.concatenate([d.B_he, d.B_fc]), d.B)
    assert np.array_equal(d.A, sim.data.A) and not np.array_equal(d.B, sim.data.B)
    rows = eff.trial(
        {"scenario": "held-b", "method": "fu", "size": 80, "noise": 1.0, "trial": 0},
        np.random.default_rng(0),
    )
    assert [r["variant"] for r in rows] == [f"fu{v}" for v in eff.VARIANTS]
    assert not any(r["failed"] for r in rows)
    ml = rows[1]
    # One draw: for an efficient estimator each part's squared error is sum_k lam_k z_k^2, lam
    # the eigenvalues of the bound's 3x3 block. Its 1 - 0.001/6 quantile (0.1 % over the six
    # parts, by Monte Carlo of that weighted chi-square), times 1.1 for the noise estimated
    # rather than known (1.02-1.08x the bound at n = 40, docs/noise-model.md), is the ceiling.
    # Measured on this draw: 0.44-2.96x the bound (Z's rotation the largest); ceilings 7.5-10.2x.
    crb = eff._held_bound(80, 0, 1.0)
    z2 = np.random.default_rng(0).standard_normal((200_000, 3)) ** 2
    for k, p in enumerate(PARTS):
        lam = np.linalg.eigvalsh(crb[3 * k : 3 * k + 3, 3 * k : 3 * k + 3])
        assert np.isclose(lam.sum(), ml[f"{p}_bound"])
        ceiling = 1.1 * np.quantile(z2 @ lam, 1 - 0.001 / 6)
        assert ml[f"{p}_sq"] < ceiling, (p, ml[f"{p}_sq"] / lam.sum(), ceiling / lam.sum())
