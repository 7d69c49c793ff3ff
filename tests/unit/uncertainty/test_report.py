"""The HTML report: self-contained, figures decodable, sections present; the predictive check."""

import base64
import io
import re
from html.parser import HTMLParser

import numpy as np
import pytest

from relax.estimate import Estimate
from relax.noise import NoiseModel
from relax.units import deg_to_rad, mm_to_m
from studies.simulate import Noise, simulate
from uncertainty.budget import accuracy_budget
from uncertainty.posterior import sample_posterior
from uncertainty.report import posterior_predictive, write_report

NOISE = Noise(B=(deg_to_rad(0.5), mm_to_m(0.5)), distribution="gaussian")


@pytest.fixture(scope="module")
def case():
    sim = simulate(30, 0, NOISE, rng=31)
    post = sample_posterior(sim.data, Estimate(*sim.truth, method="truth"), rng=0)
    return sim, post


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.stack, self.imgs, self.external = [], [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        for key in ("src", "href"):
            if key in a and not a[key].startswith("data:"):
                self.external.append(a[key])
        if tag not in ("img", "meta", "br"):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, (self.stack[-3:], tag)
        self.stack.pop()


def test_report_command_writes_a_self_contained_page(tmp_path, capsys):
    """``axbycz report`` end to end: every section and decodable figures, nothing external."""
    import matplotlib.image as mpimg

    from studies.cli import main

    data = tmp_path / "sim.npz"
    assert main(["simulate", "--out", str(data), "--n", "30", "--seed", "4", "--gaussian"]) == 0
    out = tmp_path / "rep"
    argv = [
        "report",
        str(data),
        "--target",
        "0,0,120",
        "--frame",
        "T",
        "--tracker-mm",
        "0.25",
        "--out",
        str(out),
        "--seed",
        "3",
    ]
    capsys.readouterr()
    assert main(argv) == 0
    assert "report written" in capsys.readouterr().out
    page = (out / "report.html").read_text()
    tags = _Tags()
    tags.feed(page)
    assert not tags.stack and not tags.external
    # What more data would buy: at every N the planned bound is at most the random one.
    more = page.split("What more data would buy", 1)[1].split("<img", 1)[0]
    rows = more.split("<tbody>", 1)[1].split("<tr>")[1:]
    assert len(rows) >= 3, more[:300]
    for r in rows:
        cells = [c.split("</td>")[0] for c in r.split("<td>")[1:]]
        assert float(cells[1]) <= float(cells[2]) * (1 + 1e-9)
    assert len(tags.imgs) >= 8  # budget, the cell, 3 corners, correlation, residuals, predictive
    for src in tags.imgs:
        assert src.startswith("data:image/png;base64,")
        img = mpimg.imread(io.BytesIO(base64.b64decode(src.split(",", 1)[1])), format="png")
        assert (
            img.shape[0] > 100 and img.shape[1] > 100 and img.std() > 0.01
        )  # a picture, not a blank
    for section in (
        "Estimates",
        "95 % credible intervals",
        "Accuracy budget",
        "What more data would buy",
        "The cell",
        "Corner plots",
        "Residuals",
        "Posterior predictive check",
        "Sampler diagnostics",
        "Assumptions",
        "root-sum-square",
    ):
        assert section in page, section
    assert re.search(r"acceptance fraction</td><td>0\.\d{3}", page)
    # validation on held-out folds leads (3 folds of 10), and the GUM budget follows the budget
    head = page.index("Validation: predicted against achieved")
    assert head < page.index("Estimates") and "Residuals are not accuracy" in page[head:]
    assert "Validation verdict: rotation:" in page
    assert "3 folds of the 30 joint measurements" in page
    assert page.index("Accuracy budget") < page.index("Uncertainty budget (GUM, JCGM 100)")
    assert "JCGM 101 Monte Carlo" in page and "ISO 9283" in page
    rows = dict(re.findall(r"<tr><td>([^<]+)</td><td>([\d.]+)</td></tr>", page))
    calib = float(rows["calibration, 95 % radial bound at the worst configuration"])
    total = float(rows["total, root-sum-square"])
    assert float(rows["tracker, 95 % radial bound (given (--tracker-mm))"]) == 0.25
    robot = [float(v) for k, v in rows.items() if k.startswith("robot pose at use time")]
    assert len(robot) == 1  # its source, in the label, says where its scales come from
    assert total == pytest.approx(np.sqrt(calib**2 + 0.25**2 + robot[0] ** 2), abs=3e-4)
    # an existing report is not overwritten without --force: one line on stderr
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "overwrite" in err[0]


def test_posterior_predictive_flags_a_wrong_noise_model(case):
    sim, post = case
    obs, rep = posterior_predictive(post, sim.data, rng=1)
    p_good = np.mean(rep >= obs, axis=0)
    assert np.all((p_good > 0.02) & (p_good < 0.98)), p_good
    # the same data with a noise model three times too small: replicated residuals are far too small
    small = NoiseModel(B=(NOISE.B[0] / 3, NOISE.B[1] / 3))
    wrong = sample_posterior(sim.data, post.estimate, small, rng=2)
    obs, rep = posterior_predictive(wrong, sim.data, rng=1)
    assert np.all(np.mean(rep >= obs, axis=0) < 0.01)


def test_report_bad_input(case, tmp_path):
    sim, post = case
    budget = accuracy_budget(post, sim.data, [0.0, 0.0, 0.1], "B2")
    with pytest.raises(ValueError, match="posterior"):
        write_report(None, sim.data, budget, tmp_path)
    with pytest.raises(ValueError, match="budget"):
        write_report(post, sim.data, {"total": 1}, tmp_path)


@pytest.mark.slow
def test_report_opens_with_the_verdict(case, tmp_path):
    """The banner comes before the title; an accepted inconsistent fit says not to use it."""
    sim, post = case
    budget = accuracy_budget(post, sim.data, [0.0, 0.0, 0.1], "B2")
    reason = "no X, Y, Z fits these data: median residuals 54.8 deg"
    path = write_report(
        post, sim.data, budget, tmp_path, verdict={"verdict": "inconsistent", "reasons": [reason]}
    )
    body = path.read_text().split("<body>", 1)[1]
    assert body.index("id='verdict'") < body.index("<h1>")
    assert "INCONSISTENT DATA" in body and reason in body


def test_verdict_banner():
    """Fast version of the above: the banner's text for each verdict (escaped HTML)."""
    from uncertainty.report import _verdict_html

    bad = _verdict_html({"verdict": "inconsistent", "reasons": ["median 54.8 deg > 4.6 deg"]})
    assert "INCONSISTENT DATA" in bad and "&gt; 4.6 deg" in bad and "class='warn'" in bad
    ok = _verdict_html({"verdict": "ok", "reasons": []})
    assert "Verdict: ok" in ok and "INCONSISTENT" not in ok
