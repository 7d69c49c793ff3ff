"""The tightness study (studies/catalog/tightness.py), run with its quick settings."""

import numpy as np
import pandas as pd
import pytest

from studies.catalog import tightness


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tightness")
    return out, tightness.run(out, quick=True, seed=0, progress=False)


def test_quick_run_writes_table_summary_and_figure(quick_run):
    out, summary = quick_run
    assert (out / "table.csv").exists() and (out / "summary.csv").exists()
    png = out / "tightness.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    tab = pd.read_csv(out / "summary.csv")
    cfg = tightness.QUICK
    rel = tab[tab["method"].isin(["sdp", "sdp-xy"])]
    assert len(rel) == 2 * len(cfg["sizes"]) * len(cfg["noise"])
    assert (rel["trials"] == cfg["trials"]).all()
    assert summary["tasks"] == len(cfg["sizes"]) * len(cfg["noise"]) * cfg["trials"]


def test_quick_run_certifies_at_the_paper_noise(quick_run):
    out, _ = quick_run
    tab = pd.read_csv(out / "summary.csv")
    at1 = tab[tab["method"].isin(["sdp", "sdp-xy"]) & (tab["noise"] == 1.0)]
    assert (at1["fraction_certified"] == 1.0).all()
    assert (at1["median_gap_relative"] < 1e-4).all()


def test_lm_rows_compare_against_the_certified_cost(quick_run):
    out, _ = quick_run
    rows = pd.read_csv(out / "table.csv")
    lm = rows[rows["method"].str.endswith("+two-stage")]
    assert len(lm), "no closed form registered to start LM from"
    ok = lm["rotation_cost"].notna()
    # A local minimum is never below the certified global one (up to the stated slack).
    assert (lm.loc[ok, "rotation_cost"] >= lm.loc[ok, "certified_cost"] * (1 - 1e-9) - 1e-9).all()
    worse = lm.loc[ok & lm["worse"].notna()]
    expected = (
        worse["rotation_cost"]
        > worse["certified_cost"] * (1 + tightness.WORSE_REL) + tightness.WORSE_ABS
    )
    np.testing.assert_array_equal(worse["worse"].astype(bool).to_numpy(), expected.to_numpy())
