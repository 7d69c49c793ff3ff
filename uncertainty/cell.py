r"""A picture of the calibrated cell: the frames of A X B = Y C Z at the estimate.

Everything is drawn in the navigation robot's base {B1}, in millimetres, with equal scaling
on the three axes:

- axes triads (x red, y green, z blue; pytransform3d's ``plot_transform``) of the two robot
  bases {B1} (the origin) and {B2} = Y, the navigation flange {F1} = A_i, the tracker
  {E} = A_i X, the operation flange {F2} = Y C_i and the tool / marker {T} = Y C_i Z at one
  measured configuration i, each named ``{NAME}`` beside its origin (apart from the other
  names where frames are close on the picture);
- the two sides of the loop at that configuration, A X B and Y C Z, as thin lines through the
  frames' origins;
- the origins of {F1}, {E}, {F2} and {T} over every measured configuration, as points;
- with a target point: its prediction at the estimate and, in a second, close-up panel at
  true scale, its 95 % ellipsoid (pytransform3d's ``plot_ellipsoid``) with the principal
  semi-axes and the posterior draws the ellipsoid summarises.

The ellipsoid is the Gaussian region :math:`\{e : e^T \Sigma^{-1} e \le \chi^2_3(0.95)\}` of the
covariance :math:`\Sigma` of the point predicted through the posterior draws (the same draws as
:func:`uncertainty.budget.accuracy_budget`), at the budget's worst configuration by default.
It is sub-millimetre where the cell is hundreds of millimetres across, hence the close-up.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass

import numpy as np

from relax.data import CalibrationData
from relax.units import MM_PER_M

from .budget import Budget, predict_point
from .posterior import Posterior, draws_to_transforms

__all__ = [
    "CELL_FRAMES",
    "TargetCloud",
    "cell_figure",
    "cell_frames",
    "cell_section",
    "ellipsoid_axes",
    "target_cloud",
]

#: The frames drawn as triads, with their meaning (all poses in {B1}).
CELL_FRAMES = {
    "B1": "navigation robot base (origin)",
    "B2": "operation robot base, Y",
    "F1": "navigation robot flange, A_i",
    "E": "tracker / camera, A_i X",
    "F2": "operation robot flange, Y C_i",
    "T": "tool / marker, Y C_i Z",
}

# Colours of the configuration point sets; red, green and blue stay reserved for the axes.
_POINT_COLOURS = {"F1": "tab:orange", "E": "tab:purple", "F2": "tab:brown", "T": "tab:cyan"}


@dataclass(frozen=True)
class TargetCloud:
    """A target point predicted in {B1} at one configuration, with its spread (metres).

    Attributes
    ----------
    target : ndarray, shape (3,)
        The point in ``frame``.
    frame : str
        One of :data:`uncertainty.budget.FRAMES`.
    configuration : int
        The joint measurement (A_i, C_i) it is predicted at.
    point : ndarray, shape (3,)
        Its prediction at the estimate, in {B1}.
    cov : ndarray, shape (3, 3)
        Covariance of the prediction over the posterior draws, m².
    draws : ndarray, shape (S, 3)
        The predictions through the draws, in {B1}.
    radial_95_mm : float or None
        The budget's 95 % radial bound at this configuration (mm), for the caption.
    """

    target: np.ndarray
    frame: str
    configuration: int
    point: np.ndarray
    cov: np.ndarray
    draws: np.ndarray
    radial_95_mm: float | None = None


def target_cloud(
    posterior: Posterior,
    data: CalibrationData,
    budget: Budget,
    configuration: int | None = None,
    max_draws: int = 4000,
) -> TargetCloud:
    """The budget's target through the posterior draws at one configuration.

    Parameters
    ----------
    posterior : Posterior
    data : CalibrationData
        The measurements the posterior and the budget were computed from.
    budget : Budget
        Gives the target, its frame and (by default) the configuration: its worst one.
    configuration : int, optional
        Another joint measurement to predict at, ``0 <= configuration < data.n``.
    max_draws : int
        Posterior draws used (evenly spaced subset, as in the budget).

    Returns
    -------
    TargetCloud
    """
    if not isinstance(posterior, Posterior):
        raise ValueError(f"Expected `posterior` to be a Posterior, got {type(posterior).__name__}")
    if not isinstance(budget, Budget):
        raise ValueError(f"Expected `budget` to be a Budget, got {type(budget).__name__}")
    i = budget.worst_pose if configuration is None else _configuration(configuration, data.n)
    S = len(posterior.samples)
    idx = np.linspace(0, S - 1, min(S, int(max_draws))).astype(int)
    Xs, Ys, Zs = draws_to_transforms(posterior.estimate, posterior.samples[idx])
    A, C = data.A[i : i + 1], data.C[i : i + 1]
    draws = predict_point(Xs, Ys, Zs, A, C, budget.target, budget.frame)[:, 0]
    est = (T[None] for T in posterior.estimate.transforms)
    point = predict_point(*est, A, C, budget.target, budget.frame)[0, 0]
    return TargetCloud(
        target=np.array(budget.target),
        frame=budget.frame,
        configuration=i,
        point=point,
        # about the estimate's prediction, as the budget measures its errors
        cov=(draws - point).T @ (draws - point) / len(draws),
        draws=draws,
        radial_95_mm=float(budget.per_pose[i, 0]),
    )


def ellipsoid_axes(cov, level=0.95):
    r"""Semi-axes of the Gaussian ``level`` ellipsoid :math:`e^T \Sigma^{-1} e \le \chi^2_3(level)`.

    Parameters
    ----------
    cov : array_like, shape (3, 3)
        A symmetric positive definite covariance.
    level : float
        Probability content, in (0, 1).

    Returns
    -------
    radii : ndarray, shape (3,)
        Semi-axis lengths, in the units of ``sqrt(cov)``, ascending.
    R : ndarray, shape (3, 3)
        A rotation whose columns are the semi-axes' directions.
    """
    from scipy.stats import chi2

    cov = np.asarray(cov, dtype=float)
    if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
        raise ValueError(f"Expected `cov` to be a finite 3x3 matrix, got shape {cov.shape}")
    if not 0 < level < 1:
        raise ValueError(f"Expected `level` in (0, 1), got {level!r}")
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    if w[0] <= 0:
        raise ValueError(f"Expected `cov` positive definite, got eigenvalues {w}")
    if np.linalg.det(V) < 0:  # a proper rotation for the ellipsoid's pose
        V[:, 2] = -V[:, 2]
    return np.sqrt(chi2.ppf(level, 3) * w), V


def cell_frames(X, Y, Z, A_i, C_i):
    """The poses in {B1} of the frames of :data:`CELL_FRAMES` at configuration (A_i, C_i).

    Parameters
    ----------
    X, Y, Z, A_i, C_i : array_like, shape (4, 4)
        Metres.

    Returns
    -------
    dict of str to ndarray, shape (4, 4)
    """
    X, Y, Z, A_i, C_i = (np.asarray(T, dtype=float) for T in (X, Y, Z, A_i, C_i))
    return {"B1": np.eye(4), "B2": Y, "F1": A_i, "E": A_i @ X, "F2": Y @ C_i, "T": Y @ C_i @ Z}


def _configuration(i, n):
    if isinstance(i, bool) or not isinstance(i, int | np.integer) or not 0 <= i < n:
        raise ValueError(f"Expected `configuration` an integer in [0, {n - 1}], got {i!r}")
    return int(i)


def _mm(T):
    out = np.array(T, dtype=float)
    out[..., :3, 3] *= MM_PER_M
    return out


def _equal_box(ax, points, margin=0.08):
    """Limits of one cube around ``points`` (k, 3), so that a millimetre is as long on each axis."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    half = 0.5 * (1 + 2 * margin) * max(float(np.max(hi - lo)), 1e-9)
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))


def _draw_cell(ax, frames_mm, configs_mm, triad_mm, target_mm):
    from pytransform3d.transformations import plot_transform

    pts = [T[:3, 3] for T in frames_mm.values()]
    for name, T in frames_mm.items():
        # unnamed: pytransform3d's label sits half a triad out along x+y+z, joined by a black
        # line, so near frames' labels collide; _label_frames places them once the layout is set
        plot_transform(ax, A2B=T, s=triad_mm, gid=f"frame:{name}", lw=2)
        pts += [T[:3, 3] + triad_mm * T[:3, k] for k in range(3)]
    f = frames_mm
    for chain, names, style in (
        ("A X B", ("B1", "F1", "E", "T"), "k--"),
        ("Y C Z", ("B1", "B2", "F2", "T"), "k:"),
    ):
        xyz = np.array([f[k][:3, 3] for k in names]).T
        ax.plot(*xyz, style, lw=0.8, gid=f"chain:{chain}", label=f"{chain} at this configuration")
    for name, xyz in configs_mm.items():
        ax.plot(
            *xyz.T,
            ls="",
            marker=".",
            ms=3,
            color=_POINT_COLOURS[name],
            gid=f"configurations:{name}",
            label=f"{{{name}}} origin, {len(xyz)} measured configurations",
        )
        pts += list(xyz)
    if target_mm is not None:
        ax.plot(*target_mm[:, None], ls="", marker="*", ms=12, color="gold", mec="k", gid="target")
        pts.append(target_mm)
    _equal_box(ax, np.array(pts))
    for axis, name in zip("xyz", "xyz"):
        getattr(ax, f"set_{axis}label")(f"{name} in {{B1}} [mm]")


def _display(ax, xyz):
    """Display coordinates (pixels), (k, 2), of points (k, 3) in a 3-D axes' data."""
    from mpl_toolkits.mplot3d import proj3d

    x, y, _ = proj3d.proj_transform(*np.asarray(xyz, dtype=float).T, ax.get_proj())
    return ax.transData.transform(np.column_stack([x, y]))


def _label_frames(ax, frames_mm, triad_mm, fontsize=9, offset_pt=13):
    """Name each triad ``{NAME}`` beside its origin, where it collides least with the others.

    Frames close together in the picture ({F1} and {E} for a small hand-eye offset, {F2} and
    {T}) would have their labels on top of each other at any fixed offset. Each label takes,
    among eight directions around its origin (``offset_pt`` points out), the one farthest from
    every frame's origin, the triads' tips and the labels already placed, all in display
    coordinates; the most crowded frames choose first.
    """
    names = list(frames_mm)
    origins = _display(ax, [frames_mm[k][:3, 3] for k in names])
    tips = _display(
        ax, [T[:3, 3] + triad_mm * T[:3, k] for T in frames_mm.values() for k in range(3)]
    )
    obstacles = np.concatenate([origins, tips, 0.5 * (tips + np.repeat(origins, 3, axis=0))])
    r_px = offset_pt * ax.figure.dpi / 72
    angles = np.deg2rad(np.arange(0, 360, 45) + 22.5)
    directions = np.column_stack([np.cos(angles), np.sin(angles)])
    gaps = np.linalg.norm(origins[:, None] - origins[None], axis=-1)
    np.fill_diagonal(gaps, np.inf)
    placed = []
    for j in np.argsort(gaps.min(axis=1)):
        spots = origins[j] + r_px * directions  # (8, 2)
        others = np.concatenate([obstacles, np.array(placed).reshape(-1, 2)])
        # a placed label counts double: two labels overlapping hide both names
        weight = np.r_[np.ones(len(obstacles)), np.full(len(placed), 0.5)]
        clearance = (np.linalg.norm(spots[:, None] - others[None], axis=-1) * weight).min(axis=1)
        k = int(np.argmax(clearance))
        placed.append(spots[k])
        ax.annotate(
            f"{{{names[j]}}}",
            xy=ax.transData.inverted().transform(origins[j]),
            xytext=tuple(offset_pt * directions[k]),
            textcoords="offset points",
            ha="center",
            va="center",
            fontsize=fontsize,
            gid=f"label:{names[j]}",
        )


def _draw_closeup(ax, cloud: TargetCloud, level, max_points):
    from pytransform3d.plot_utils import plot_ellipsoid

    cov_mm = cloud.cov * MM_PER_M**2
    radii, R = ellipsoid_axes(cov_mm, level)
    pose = np.eye(4)
    pose[:3, :3] = R
    plot_ellipsoid(ax, radii=radii, A2B=pose, wireframe=True, color="tab:red", alpha=0.35)
    ax.collections[-1].set_gid("ellipsoid")
    for k in range(3):
        a = radii[k] * R[:, k]
        ax.plot(*np.array([-a, a]).T, color="tab:red", lw=1.5, gid=f"ellipsoid-axis:{k}")
    e = (cloud.draws - cloud.point) * MM_PER_M
    e = e[np.linspace(0, len(e) - 1, min(len(e), max_points)).astype(int)]
    ax.plot(*e.T, ls="", marker=".", ms=1.5, color="0.35", alpha=0.5, gid="draws")
    ax.plot([0], [0], [0], ls="", marker="*", ms=12, color="gold", mec="k")
    _equal_box(ax, np.concatenate([e, (radii * R).T, -(radii * R).T]), margin=0.02)
    for axis in "xyz":
        getattr(ax, f"set_{axis}label")(f"{axis} offset in {{B1}} [mm]")
    radial = (
        ""
        if cloud.radial_95_mm is None
        else f"; budget's 95 % radial bound {cloud.radial_95_mm:.3f} mm"
    )
    ax.set_title(
        f"target at configuration {cloud.configuration}, true scale: "
        f"{100 * level:.0f} % ellipsoid,\n"
        f"semi-axes {', '.join(f'{r:.3f}' for r in radii[::-1])} mm{radial}",
        fontsize=9,
    )
    return radii


def _legend(fig, ax, triad_mm, with_target):
    from matplotlib.lines import Line2D

    def proxy(line):  # the 3-px configuration points, enlarged to be seen in the legend
        if line.get_marker() != ".":
            return line
        return Line2D(
            [], [], ls="", marker=".", ms=8, color=line.get_color(), label=line.get_label()
        )

    axes = [Line2D([], [], color=c, lw=2, label=f"{a} axis") for a, c in zip("xyz", "rgb")]
    axes[0].set_label(f"x axis (triads {triad_mm:.0f} mm long)")
    handles = axes + [proxy(h) for h in ax.get_legend_handles_labels()[0]]
    if with_target:
        handles += [
            Line2D(
                [], [], ls="", marker="*", ms=10, color="gold", mec="k", label="target (estimate)"
            ),
            Line2D([], [], color="tab:red", label="95 % ellipsoid and its semi-axes"),
            Line2D(
                [],
                [],
                ls="",
                marker=".",
                ms=6,
                color="0.35",
                label="target through posterior draws",
            ),
        ]
    return fig.legend(
        handles=handles,
        loc="lower left",
        bbox_to_anchor=(0.01, 0.05),
        fontsize=7,
        ncol=3 if with_target else 2,
        frameon=False,
    )


def _caption(fig, text, fontsize=7):
    """The caption at the foot of the figure, wrapped to the figure's width as rendered.

    ``Figure.text`` does not wrap outside pyplot's layout engine, and a width in characters
    fitted to one figure size runs off a narrower one: the lines are shortened until the
    rendered text fits, with a margin: hinted glyphs are wider at some resolutions than at the
    figure's own (by 3 % at 110 dpi against 100).
    """
    renderer = fig.canvas.get_renderer()
    caption = fig.text(0.01, 0.005, text, ha="left", va="bottom", fontsize=fontsize)
    width = len(text)
    while caption.get_window_extent(renderer).x1 > 0.93 * fig.bbox.width and width > 40:
        width = int(width * 0.9)
        caption.set_text(textwrap.fill(text, width))
    return caption


def _stack_foot(fig, caption, legend, gap=0.012):
    """Legend above the caption, the axes above the legend; returns the axes' bottom (fraction)."""
    renderer = fig.canvas.get_renderer()
    top = caption.get_window_extent(renderer).y1 / fig.bbox.height
    legend.set_bbox_to_anchor((0.01, top + gap), transform=fig.transFigure)
    return legend.get_window_extent(renderer).y1 / fig.bbox.height + gap


def cell_figure(
    X,
    Y,
    Z,
    data: CalibrationData,
    *,
    configuration: int | None = None,
    target: TargetCloud | None = None,
    level: float = 0.95,
    title: str | None = None,
    max_points: int = 1500,
):
    """The calibrated cell as a matplotlib Figure (see the module docstring).

    Parameters
    ----------
    X, Y, Z : array_like, shape (4, 4)
        The estimate (metres).
    data : CalibrationData
        Its joint measurements give the configurations drawn.
    configuration : int, optional
        The measurement whose frames are drawn as triads; default the target's
        configuration, else 0.
    target : TargetCloud, optional
        From :func:`target_cloud`: adds the target and the close-up of its ellipsoid.
    level : float
        Probability content of the ellipsoid.
    title : str, optional
    max_points : int
        Posterior draws shown in the close-up (evenly spaced subset).

    Returns
    -------
    matplotlib.figure.Figure
        Axes ``fig.axes[0]`` (the cell) and, with a target, ``fig.axes[1]`` (the close-up).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not isinstance(data, CalibrationData):
        raise ValueError(f"Expected `data` to be a CalibrationData, got {type(data).__name__}")
    if target is not None and not isinstance(target, TargetCloud):
        raise ValueError(f"Expected `target` to be a TargetCloud, got {type(target).__name__}")
    if configuration is None:
        configuration = 0 if target is None else target.configuration
    i = _configuration(configuration, data.n)
    if target is not None and target.configuration != i:
        raise ValueError(
            f"Expected `configuration` to be the target's ({target.configuration}), got {i}"
        )
    frames = {k: _mm(T) for k, T in cell_frames(X, Y, Z, data.A[i], data.C[i]).items()}
    configs = {
        k: _mm(T)[:, :3, 3]
        for k, T in (
            ("F1", data.A),
            ("E", data.A @ X),
            ("F2", Y @ data.C),
            ("T", Y @ data.C @ Z),
        )
    }
    origins = np.array([T[:3, 3] for T in frames.values()])
    # triads a tenth of the cell's size: visible, yet short of the neighbouring frames
    triad = max(0.1 * float(np.max(np.ptp(origins, axis=0))), 1.0)
    fig = Figure(figsize=(13.5, 6.8) if target is not None else (8.5, 7.5))
    FigureCanvasAgg(fig)  # a renderer to measure the caption and the legend with
    ax = fig.add_subplot(1, 2 if target is not None else 1, 1, projection="3d")
    point = None if target is None else target.point * MM_PER_M
    _draw_cell(ax, frames, configs, triad, point)
    ax.set_title(f"the cell in {{B1}}, frames at configuration {i} (mm, equal scale)", fontsize=9)
    if target is not None:
        closeup = fig.add_subplot(1, 2, 2, projection="3d")
        _draw_closeup(closeup, target, level, max_points)
    legend = _legend(fig, ax, triad, target is not None)
    names = "; ".join(f"{{{k}}} {v}" for k, v in CELL_FRAMES.items())
    if target is not None:
        where = ", ".join(f"{v:.1f}" for v in target.target * MM_PER_M)
        names += f". Target ({where}) mm in {{{target.frame}}}"
    bottom = _stack_foot(fig, _caption(fig, names), legend)
    fig.suptitle(title or "Calibrated cell", fontsize=11, y=0.98)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=max(bottom, 0.2), top=0.86, wspace=0.05)
    _label_frames(ax, frames, triad)  # in display coordinates: after the layout is final
    return fig


def cell_section(posterior: Posterior, data: CalibrationData, budget: Budget, level: float = 0.95):
    """The report's picture of the cell and a note of what it shows.

    Parameters
    ----------
    posterior : Posterior
    data : CalibrationData
    budget : Budget
        Its target is drawn at its worst configuration.
    level : float
        Probability content of the ellipsoid.

    Returns
    -------
    fig : matplotlib.figure.Figure
        From :func:`cell_figure`.
    note : str
        Plain text: the configuration, the frames' origins in {B1} (mm), the triads' length,
        the ellipsoid's semi-axes and how they relate to the budget's radial bound.
    """
    cloud = target_cloud(posterior, data, budget)
    X, Y, Z = posterior.estimate.transforms
    fig = cell_figure(X, Y, Z, data, target=cloud, level=level, title="The calibrated cell")
    i = cloud.configuration
    frames = cell_frames(X, Y, Z, data.A[i], data.C[i])
    where = ", ".join(
        f"{{{k}}} ({', '.join(f'{v:.0f}' for v in T[:3, 3] * MM_PER_M)})"
        for k, T in frames.items()
        if k != "B1"
    )
    radii, _ = ellipsoid_axes(cloud.cov * MM_PER_M**2, level)
    axes = ", ".join(f"{r:.3f}" for r in radii[::-1])
    note = (
        f"Left: the frames as axes triads (x red, y green, z blue) at configuration {i}, "
        f"the budget's worst, in the navigation robot's base {{B1}} (mm, equal scale); "
        f"origins {where} mm; the points are the origins of {{F1}}, {{E}}, {{F2}} and {{T}} "
        f"at all {data.n} measured configurations. Right: the target at true scale around "
        f"its prediction, with its {100 * level:.0f} % ellipsoid (semi-axes {axes} mm; the "
        f"Gaussian region of the covariance of the target through the posterior draws shown). "
        f"The budget's 95 % radial bound, {cloud.radial_95_mm:.3f} mm, is a quantile of the "
        f"distance alone; for a Gaussian it cannot exceed the ellipsoid's longest semi-axis."
    )
    return fig, note
