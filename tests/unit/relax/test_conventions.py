"""Convention hypotheses (relax.diagnostics.conventions, hypotheses, held_still).

Independent checks: the exact symmetry A X B = Y C Z <=> C Z B^-1 = Y^-1 A X on noise-free
data (zero residuals); exact recovery of a planted mistake on noise-free data (the repaired
arrays equal the clean ones); the translation scale of a least-squares system solved on exact
data; the NAO data's held-still groups as the source's .mat cells state them; the planted
mistakes of studies.planted repaired to within 10 % of the clean set's calibration (one draw
each here, 20 draws and NAO in the slow test).
"""

import numpy as np
import pytest

from relax.data import CalibrationData
from relax.diagnostics.conventions import rank_hypotheses
from relax.diagnostics.held_still import detect_held_still, tag_held_still
from relax.diagnostics.hypotheses import Hypothesis, apply_hypothesis, partner_estimate
from relax.repair import repair_data
from relax.residuals import tangent_residuals
from relax.translation import solve_translations_and_scale
from studies.planted import MISTAKES, NAO_REPEATABILITY, plant, rates, trial
from studies.simulate import B_ONLY, noisy_data, random_design, simulated_set


@pytest.fixture(scope="module")
def exact():
    return random_design(40, seed=5)


def test_partner_fits_exactly(exact):
    """The partner hypothesis fits noise-free data exactly at (Z, Y^-1, X)."""
    d = exact.data
    involutions = (Hypothesis(inverted="AB"), Hypothesis(swap=True), Hypothesis(True, "AC"))
    for h in involutions:
        planted = apply_hypothesis(d, h)  # undoing h of a file is also planting it
        back = apply_hypothesis(planted, h)  # these are involutions
        assert np.allclose(back.A, d.A) and np.allclose(back.C, d.C)
    p = apply_hypothesis(d, Hypothesis().partner())
    r = tangent_residuals(p.A, p.B, p.C, *partner_estimate(exact.truth), jacobian=False)[0]
    assert np.abs(r).max() < 1e-9
    assert Hypothesis().class_key() == Hypothesis(swap=True, inverted="B").class_key()
    assert Hypothesis().class_key() != Hypothesis(swap=True).class_key()


def test_scale_least_squares_exact(exact):
    """B's translations x0.01 on exact data: the LS factor is 100 and X, Y, Z are recovered."""
    d = exact.data
    B = np.array(d.B)
    B[:, :3, 3] *= 0.01
    R = [T[:3, :3] for T in exact.truth]
    X, Y, Z, s = solve_translations_and_scale(d.A, B, d.C, *R)
    assert s == pytest.approx(100.0, rel=1e-9)
    for got, want in zip((X, Y, Z), exact.truth):
        assert np.allclose(got, want, atol=1e-9)


@pytest.mark.parametrize("mistake", ["C inverted", "B x1000", "B one row late"])
def test_exact_recovery(exact, mistake):
    """Noise-free data with a planted mistake come back exactly, the change named."""
    planted = plant(exact.data, mistake)
    fixed, changes, ranking, _ = repair_data(planted)
    assert ranking.verdict == "repair" and changes
    # B one row late: the plant drops the first row of A and C and the last of B, the repair one
    # more row, so clean rows 1 .. n - 2 remain.
    ref = exact.data.subset(np.arange(1, 1 + fixed.n)) if mistake.endswith("late") else exact.data
    for m in "ABC":
        assert np.allclose(getattr(fixed, m), getattr(ref, m), atol=1e-9), m


def test_robots_exchanged_told_from_B_inverted():
    """Inside the class {robots exchanged, B inverted}, B-only noise tells the truth (lever arm)."""
    sim = random_design(60, seed=2)
    d = noisy_data(sim, B_ONLY, np.random.default_rng(0))
    for mistake, word in (("robots exchanged", "exchanged"), ("B inverted", "B inverted")):
        r = rank_hypotheses(plant(d, mistake))
        assert r.verdict == "repair"
        assert word in r.best.hypothesis.label()
        assert r.best.partner_score - r.best.score > r.decisive


def test_clean_set_unchanged():
    d, _ = simulated_set(7, n=60)
    fixed, changes, ranking, runs = repair_data(d)
    assert ranking.verdict == "nothing to repair" and changes == [] and runs == []
    assert fixed is d
    assert ranking.margin > ranking.decisive


def test_no_fit():
    """Unrelated A, B, C: nothing fits, nothing is written."""
    rng = np.random.default_rng(3)
    from relax.se3 import exp_se3

    d = CalibrationData(*exp_se3(rng.standard_normal((3, 15, 6))))
    fixed, changes, ranking, _ = repair_data(d)
    assert ranking.verdict == "no fit" and fixed is None and changes == []


def test_held_still_nao(nao):
    """At the NAO robots' repeatability, the held-still groups come back as the .mat cells hold
    them (3 + 3 still poses of 49, 50, 50 rows); at the default 0.01 deg / 0.1 mm, none."""
    joint = CalibrationData(nao.A, nao.B, nao.C)
    runs = detect_held_still(joint, NAO_REPEATABILITY)
    assert [(r.kind, r.rows) for r in runs] == [("A", 49), ("A", 50), ("A", 50)] + [
        ("C", 49),
        ("C", 50),
        ("C", 50),
    ]
    tagged, labels = tag_held_still(joint, runs)
    assert np.array_equal(tagged.A_he, nao.A_he) and np.array_equal(tagged.he_group, nao.he_group)
    assert np.array_equal(tagged.C_fc, nao.C_fc) and np.array_equal(tagged.fc_group, nao.fc_group)
    assert detect_held_still(joint) == []
    assert tag_held_still(nao, runs)[0] is nao  # the groups it states already are kept


def test_bad_arguments(exact):
    with pytest.raises(ValueError, match="inverted"):
        Hypothesis(inverted="AD")
    with pytest.raises(ValueError, match="lag"):
        Hypothesis(lag=1)
    with pytest.raises(ValueError, match="repeatability"):
        detect_held_still(exact.data, (0.0, 1.0))
    with pytest.raises(ValueError, match="10 joint"):
        rank_hypotheses(exact.data.subset(np.arange(8)))


@pytest.mark.parametrize("mistake", MISTAKES)
def test_planted_one_draw(mistake):
    """One simulated draw (n = 60) per planted mistake: repaired to within 10 % of clean."""
    from studies.planted import held_still_set

    clean = (
        held_still_set(11, n=60, m=20)
        if mistake == "held still untagged"
        else simulated_set(11, n=60)[0]
    )
    out = trial(clean, mistake)
    assert out["ok"], out


@pytest.mark.slow
def test_planted_rates():
    """20 draws (n = 120) and NAO per mistake: >= 95 % within 10 % of the clean medians."""
    rows = rates(draws=20, n=120)
    for mistake in MISTAKES:
        mine = [r for r in rows if r["mistake"] == mistake]
        assert np.mean([r["ok"] for r in mine]) >= 0.95, (mistake, mine)


def test_rigidity_of_held_still_runs():
    """A simulated held-still run is one rigid chain, with B inverted or scaled alike (the angle
    invariant no convention changes); a marker that turns about a fixed flange axis with robot 2's
    motion is not, and the sentence says where."""
    from relax.diagnostics.held_still import StillRun, rigidity, rigidity_sentence
    from relax.so3 import exp_so3
    from studies.planted import held_still_set, untag

    d = untag(held_still_set(3, n=40, m=20))
    run = StillRun("A", 0, 20, 0.0, 0.0)
    clean = rigidity(d, run)
    assert clean["rigid"] and clean["moving"] == "CB" and clean["mismatch_deg"] < 1.0
    for h in (Hypothesis(inverted="B"), Hypothesis(scale=0.01)):
        again = rigidity(apply_hypothesis(d, h), run)
        assert again["mismatch_deg"] == pytest.approx(clean["mismatch_deg"], abs=1e-9)
    # The marker turns about a fixed axis in its own frame, by up to 69 deg over the run.
    turn = np.array([np.eye(4)] * d.n)
    angles = np.linspace(0.0, 1.2, 20)
    turn[:20, :3, :3] = exp_so3(np.outer(angles, [0.0, 0.6, 0.8]))
    bent = CalibrationData(d.A, d.B @ turn, d.C)
    rec = rigidity(bent, run)
    assert not rec["rigid"] and rec["mismatch_deg"] > 5.0
    text = rigidity_sentence({**run.to_dict(), "rigidity": rec})
    assert text.startswith("rows 0-19 (robot 1 (A) held still)") and "not one rigid chain" in text
