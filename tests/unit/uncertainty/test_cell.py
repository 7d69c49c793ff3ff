"""The cell picture: geometry read back from the Figure's artists, against independent numbers."""

import numpy as np
import pytest
from scipy.stats import chi2

from relax.estimate import Estimate
from studies.simulate import Noise, simulate
from uncertainty.budget import accuracy_budget, point_jacobian
from uncertainty.cell import (
    CELL_FRAMES,
    TargetCloud,
    cell_figure,
    cell_section,
    ellipsoid_axes,
    target_cloud,
)
from uncertainty.posterior import sample_posterior

MM = 1e3
DEG = np.pi / 180
CHI2_95 = chi2.ppf(0.95, 3)


@pytest.fixture(scope="module")
def exact():
    """Noise-free data: the tool's pose seen through the tracker, A X B, equals Y C Z."""
    sim = simulate(12, 0, Noise(), rng=5)
    return sim.data, sim.truth


@pytest.fixture(scope="module")
def noisy():
    sim = simulate(30, 0, Noise(B=(0.5 * DEG, 0.5e-3), distribution="gaussian"), rng=31)
    post = sample_posterior(sim.data, Estimate(*sim.truth, method="truth"), rng=0)
    budget = accuracy_budget(post, sim.data, [0.0, 0.0, 0.12], "T", rng=0)
    return sim.data, post, budget


def _lines(ax, gid):
    return [ln for ln in ax.get_lines() if ln.get_gid() == gid]


def _xyz(line):
    return np.array(line.get_data_3d(), dtype=float).T  # (k, 3)


def test_triads_sit_at_the_frames_of_the_chain(exact):
    data, (X, Y, Z) = exact
    i = 7
    fig = cell_figure(X, Y, Z, data, configuration=i)
    ax = fig.axes[0]
    A, B, C = data.A[i], data.B[i], data.C[i]
    # expected poses written out from the conventions' table; {T} through the tracker's side
    expected = {"B1": np.eye(4), "B2": Y, "F1": A, "E": A @ X, "F2": Y @ C, "T": A @ X @ B}
    assert set(CELL_FRAMES) == set(expected)
    lengths = []
    for name, T in expected.items():
        lines = _lines(ax, f"frame:{name}")
        axes = [ln for ln in lines if ln.get_color() in ("r", "g", "b")]
        assert [ln.get_color() for ln in axes] == ["r", "g", "b"], name
        for k, ln in enumerate(axes):
            start, end = _xyz(ln)
            np.testing.assert_allclose(start, T[:3, 3] * MM, atol=1e-6, err_msg=name)
            d = end - start
            lengths.append(np.linalg.norm(d))
            np.testing.assert_allclose(d / lengths[-1], T[:3, k], atol=1e-9, err_msg=name)
    # one triad length for all, a tenth of the largest spread of the frames' origins
    origins = np.array([T[:3, 3] for T in expected.values()]) * MM
    np.testing.assert_allclose(lengths, 0.1 * np.ptp(origins, axis=0).max(), rtol=1e-9)
    labels = {t.get_text() for t in ax.texts}
    assert {f"{{{k}}}" for k in expected} <= labels
    # the measured configurations: every origin, all n of them
    for name, Ts in (("F1", data.A), ("E", data.A @ X), ("T", data.A @ X @ data.B)):
        (pts,) = _lines(ax, f"configurations:{name}")
        np.testing.assert_allclose(_xyz(pts), Ts[:, :3, 3] * MM, atol=1e-6, err_msg=name)
    # the two sides of the loop meet at {T}
    for chain in ("A X B", "Y C Z"):
        (ln,) = _lines(ax, f"chain:{chain}")
        np.testing.assert_allclose(_xyz(ln)[-1], expected["T"][:3, 3] * MM, atol=1e-6)


def test_equal_scaling_units_and_legend(exact):
    data, (X, Y, Z) = exact
    ax = cell_figure(X, Y, Z, data).axes[0]
    spans = [np.diff(lim)[0] for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    np.testing.assert_allclose(spans, spans[0], rtol=1e-12)
    np.testing.assert_allclose(ax.get_box_aspect(), ax.get_box_aspect()[0], rtol=1e-12)
    assert all("[mm]" in lab for lab in (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()))
    # every artist drawn lies inside the cube
    lo, hi = np.array([ax.get_xlim(), ax.get_ylim(), ax.get_zlim()]).T
    for ln in ax.get_lines():
        p = _xyz(ln)
        assert np.all(p >= lo) and np.all(p <= hi), ln.get_gid()
    texts = [t.get_text() for t in ax.figure.legends[0].get_texts()]
    assert any("triads" in t and "mm" in t for t in texts)
    assert any("{T} origin, 12 measured configurations" in t for t in texts)


def _gaussian_cloud(cov_mm2, n=4000, seed=0):
    rng = np.random.default_rng(seed)
    point = np.array([0.4, -0.1, 0.3])
    draws = point + rng.multivariate_normal(np.zeros(3), cov_mm2, n) / MM
    return TargetCloud(np.zeros(3), "T", 3, point, cov_mm2 / MM**2, draws, 1.0)


def test_ellipsoid_axes_follow_the_covariance(exact):
    data, (X, Y, Z) = exact
    Q, _ = np.linalg.qr(np.random.default_rng(1).standard_normal((3, 3)))
    cov = Q @ np.diag([4.0, 1.0, 0.25]) @ Q.T  # mm^2, a rotated ellipsoid
    cloud = _gaussian_cloud(cov)
    fig = cell_figure(X, Y, Z, data, target=cloud)
    close = fig.axes[1]
    Sinv = np.linalg.inv(cov)
    semi = []
    for k in range(3):
        (ln,) = _lines(close, f"ellipsoid-axis:{k}")
        a, b = _xyz(ln)
        np.testing.assert_allclose(a + b, 0, atol=1e-12)  # centred on the estimate's prediction
        semi.append(b)
    semi = np.array(semi)
    # each semi-axis is on the boundary e' S^-1 e = chi2_3(0.95) and an eigenvector of S
    np.testing.assert_allclose(np.einsum("ki,ij,kj->k", semi, Sinv, semi), CHI2_95, rtol=1e-10)
    for s in semi:
        Ss = cov @ s
        np.testing.assert_allclose(np.cross(Ss, s), 0, atol=1e-10)
    np.testing.assert_allclose(semi @ semi.T, np.diag(np.sum(semi**2, axis=1)), atol=1e-10)
    np.testing.assert_allclose(
        np.sort(np.linalg.norm(semi, axis=1)), np.sqrt(CHI2_95 * np.array([0.25, 1, 4])), rtol=1e-10
    )
    # pytransform3d's wireframe: every vertex on the same boundary (mpl keeps 3-D segments there)
    (wire,) = [c for c in close.collections if c.get_gid() == "ellipsoid"]
    v = np.concatenate([np.asarray(s, dtype=float) for s in wire._segments3d])
    np.testing.assert_allclose(np.einsum("ki,ij,kj->k", v, Sinv, v), CHI2_95, rtol=1e-9)
    # and about 95 % of the draws the close-up shows fall inside it (Binomial sd 0.0034)
    e = (cloud.draws - cloud.point) * MM
    assert abs(np.mean(np.einsum("ki,ij,kj->k", e, Sinv, e) <= CHI2_95) - 0.95) < 0.015
    # the target's star in the cell panel is at its prediction
    (star,) = _lines(fig.axes[0], "target")
    np.testing.assert_allclose(_xyz(star)[0], cloud.point * MM)
    spans = [np.diff(lim)[0] for lim in (close.get_xlim(), close.get_ylim(), close.get_zlim())]
    np.testing.assert_allclose(spans, spans[0], rtol=1e-12)


def test_target_cloud_agrees_with_the_laplace_propagation(noisy):
    data, post, budget = noisy
    cloud = target_cloud(post, data, budget)
    i = cloud.configuration
    assert i == budget.worst_pose
    X, Y, Z = post.estimate.transforms
    np.testing.assert_allclose(cloud.point, (Y @ data.C[i] @ Z @ [0, 0, 0.12, 1])[:3], atol=1e-12)
    # a second method: the Laplace covariance propagated linearly
    J = point_jacobian(X, Y, Z, data.A[i : i + 1], data.C[i : i + 1], [0, 0, 0.12], "T")[0]
    lin = J @ post.laplace @ J.T
    ratio = np.linalg.eigvals(np.linalg.solve(lin, cloud.cov)).real
    assert np.all((ratio > 0.75) & (ratio < 1.33)), ratio
    radii, _ = ellipsoid_axes(cloud.cov * MM**2)
    assert cloud.radial_95_mm == pytest.approx(budget.calibration_95)
    assert cloud.radial_95_mm <= radii.max()
    e = (cloud.draws - cloud.point) * MM
    inside = np.einsum("ki,ij,kj->k", e, np.linalg.inv(cloud.cov * MM**2), e) <= CHI2_95
    assert abs(inside.mean() - 0.95) < 0.03
    fig, note = cell_section(post, data, budget)
    assert len(fig.axes) == 2 and f"configuration {i}" in note and "semi-axes" in note


def test_bad_input(exact, noisy):
    data, (X, Y, Z) = exact
    with pytest.raises(ValueError, match=r"`configuration` an integer in \[0, 11\], got 12"):
        cell_figure(X, Y, Z, data, configuration=12)
    with pytest.raises(ValueError, match="`data` to be a CalibrationData"):
        cell_figure(X, Y, Z, {"A": 1})
    with pytest.raises(ValueError, match="`target` to be a TargetCloud"):
        cell_figure(X, Y, Z, data, target=(0, 0, 0))
    with pytest.raises(ValueError, match="target's \\(3\\), got 4"):
        cell_figure(X, Y, Z, data, configuration=4, target=_gaussian_cloud(np.eye(3)))
    with pytest.raises(ValueError, match="`cov` positive definite"):
        ellipsoid_axes(np.diag([1.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="`cov` to be a finite 3x3"):
        ellipsoid_axes(np.eye(2))
    with pytest.raises(ValueError, match="`level` in"):
        ellipsoid_axes(np.eye(3), level=1.0)
    ndata, post, budget = noisy
    with pytest.raises(ValueError, match="`budget` to be a Budget"):
        target_cloud(post, ndata, {"target": 0})
    with pytest.raises(ValueError, match="`posterior` to be a Posterior"):
        target_cloud(None, ndata, budget)


# -- what a reader sees: labels apart, every line explained, nothing cut (rendered with Agg) ----

FRAME_LABELS = {f"{{{k}}}" for k in CELL_FRAMES}


def _figures(exact):
    """``{kind: (figure, configuration drawn)}``, with and without a target."""
    data, (X, Y, Z) = exact
    # configuration 7: {F1} and {E} nearly coincide on the picture, as {F2} and {T} do
    cloud = _gaussian_cloud(np.diag([4.0, 1.0, 0.25]))
    return {
        "plain": (cell_figure(X, Y, Z, data, configuration=7), 7),
        "target": (cell_figure(X, Y, Z, data, target=cloud), cloud.configuration),
    }


@pytest.mark.parametrize("dpi", [100, 110])
def test_frame_labels_are_apart_and_beside_their_frames(exact, dpi):
    from mpl_toolkits.mplot3d import proj3d

    from uncertainty.cell import cell_frames

    data, (X, Y, Z) = exact
    for kind, (fig, i) in _figures(exact).items():
        fig.set_dpi(dpi)
        ax = fig.axes[0]
        renderer = fig.canvas.get_renderer()
        boxes = {
            t.get_text(): t.get_window_extent(renderer)
            for t in ax.texts
            if t.get_text() in FRAME_LABELS
        }
        assert set(boxes) == FRAME_LABELS, kind
        names = sorted(boxes)
        for a in range(len(names)):
            for b in range(a + 1, len(names)):
                assert not boxes[names[a]].overlaps(boxes[names[b]]), (kind, names[a], names[b])
        # each near its own frame's origin as projected: within the label's size and two heights
        for name, T in cell_frames(X, Y, Z, data.A[i], data.C[i]).items():
            x, y, _ = proj3d.proj_transform(*(T[:3, 3] * MM), ax.get_proj())
            origin = ax.transData.transform((x, y))
            box = boxes[f"{{{name}}}"]
            centre = np.array([(box.x0 + box.x1) / 2, (box.y0 + box.y1) / 2])
            assert np.linalg.norm(centre - origin) < 2.5 * box.height + box.width / 2, name


def test_every_line_drawn_is_in_the_legend(exact):
    from matplotlib.colors import to_rgba

    def style(line):
        if line.get_linestyle() in ("None", "", " "):
            return ("marker", line.get_marker(), to_rgba(line.get_color()))
        return ("line", line.get_linestyle(), to_rgba(line.get_color()))

    for fig, _ in _figures(exact).values():
        shown = {style(h) for h in fig.legends[0].legend_handles}
        for line in fig.axes[0].get_lines():
            if line.get_visible() and len(line.get_xdata()):
                assert style(line) in shown, (line.get_gid(), style(line))


@pytest.mark.parametrize("dpi", [100, 110, 200])
def test_caption_and_legend_fit_below_the_axes(exact, dpi):
    for kind, (fig, _) in _figures(exact).items():
        fig.set_dpi(dpi)
        renderer = fig.canvas.get_renderer()
        (caption,) = [t for t in fig.texts if t.get_text().startswith("{B1}")]
        cap = caption.get_window_extent(renderer)
        leg = fig.legends[0].get_window_extent(renderer)
        assert 0 <= cap.x0 and cap.x1 <= fig.bbox.width and cap.y0 >= 0, (kind, cap)
        assert "tool / marker, Y C_i Z" in " ".join(caption.get_text().split()), kind
        assert leg.x1 <= fig.bbox.width and leg.y0 >= cap.y1, (kind, leg, cap)
        assert fig.axes[0].get_position().y0 * fig.bbox.height >= leg.y1, kind
