"""The relaxation laboratory (studies/catalog/relaxations.py), run with its quick settings.

Independent references: the direct Clarabel paths certify every section 3.1 data set at these
noise levels (studies/RESULTS.md, ``tightness``), so the cvxpy full solves of the joint and
conditional lifts must be cost- and rank-tight; a valid bound is never above the cost.
"""

import pandas as pd
import pytest

from studies.catalog import relaxations


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("relaxations")
    return out, relaxations.run(out, quick=True, seed=0, progress=False)


def test_quick_run_writes_table_summary_figure_and_page_table(quick_run):
    out, summary = quick_run
    png = out / "relaxations.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    tab = pd.read_csv(out / "summary.csv")
    cfg = relaxations.QUICK
    assert len(tab) == len(relaxations.RELAXATIONS) * len(cfg["sizes"]) * len(cfg["noise"])
    assert (tab["trials"] == cfg["trials"]).all()
    assert summary["tasks"] == len(cfg["sizes"]) * len(cfg["noise"]) * cfg["trials"]
    assert "| joint/default |" in relaxations.page_table(out)


def test_joint_and_conditional_full_solves_are_tight(quick_run):
    out, _ = quick_run
    t = pd.read_csv(out / "table.csv")
    full = t[t["relaxation"].isin(["joint", "conditional"])]
    assert len(full) == 3 * len(relaxations.QUICK["sizes"]) * len(relaxations.QUICK["noise"])
    # Clarabel at 1e-10 tolerances sometimes stops "optimal_inaccurate"; the gap below judges
    assert full["full_status"].isin(["optimal", "optimal_inaccurate"]).all()
    assert full["cost_tight"].astype(bool).all() and full["rank_tight"].astype(bool).all()
    # the bound of a solve and of a dual check is never above the cost (to solver accuracy)
    assert (full["full_gap"] >= -relaxations.TOL_FULL).all()
    assert (t["check_gap"] >= -relaxations.TOL_CHECK).all()
    # the joint dual check certifies the polished truth at these noise levels
    assert t[t["relaxation"] == "joint"]["check_tight"].astype(bool).all()


def test_se3_rows_have_a_dual_check_and_no_full_solve(quick_run):
    out, _ = quick_run
    t = pd.read_csv(out / "table.csv")
    se3 = t[t["relaxation"] == "se3"]
    assert set(se3["set"]) == {"default", "redundant", "learned"}
    assert se3["check_time_s"].notna().all() and se3["full_gap"].isna().all()
    assert (se3["constraint_rows"] > 0).all()


def test_se3_redundant_is_tight_on_the_quick_grid_and_the_other_sets_are_not(quick_run):
    """What the study's page reports (750/750 tight for se3/redundant at every n and noise,
    0/750 for se3/default and se3/learned) holds on each cell of the quick grid."""
    out, _ = quick_run
    t = pd.read_csv(out / "table.csv")
    cells = len(relaxations.QUICK["sizes"]) * len(relaxations.QUICK["noise"])
    cert = t[t["method"] == "se3/redundant"]
    assert len(cert) == cells * relaxations.QUICK["trials"]
    assert cert["check_tight"].astype(bool).all()
    assert (cert["check_gap"] <= relaxations.TOL_CHECK).all() and (
        cert["reduced_eigenvalue"] > 0
    ).all()
    others = t[t["method"].isin(["se3/default", "se3/learned"])]
    assert len(others) == 2 * cells and not others["check_tight"].astype(bool).any()
    assert (others["reduced_eigenvalue"] < 0).all()
