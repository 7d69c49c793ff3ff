"""A self-contained HTML report of a calibration's posterior and accuracy budget.

One file, ``report.html``, with every figure embedded as a base64 PNG (no
external files, scripts or fonts), so it opens in any browser, offline, and
can be attached to a record. Sections: estimates, 95 % intervals, the accuracy
budget, corner plots, residual and posterior-predictive plots, sampler
diagnostics, assumptions.
"""

from __future__ import annotations

import html
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from relax.units import DEG_PER_RAD, MM_PER_M, m_to_mm, rad_to_deg

from ._html import png as _png
from ._html import table as _table
from .budget import FRAMES, Budget
from .cell import cell_section
from .posterior import Posterior

__all__ = ["write_report", "posterior_predictive", "MODEL_ASSUMPTIONS"]


#: The model's assumptions, printed in every report.
MODEL_ASSUMPTIONS = (
    "Likelihood: the residual of each predicted B against the measured B, "
    "log(B^-1 (A X)^-1 Y C Z), is Gaussian in B's tangent space (right perturbation, rotation "
    "first), independent across measurements.",
    "A and C noise, where given or estimated, enters to first order through adjoints, with each "
    "measurement's covariance evaluated at the estimate; estimated, it is A's and C's rotation "
    "noise (their translation noise is not separable from B's and is part of its translation "
    "scale).",
    "Prior: uniform over X, Y, Z with respect to the Haar measure of SE(3)^3; B's unknown noise "
    "scales get p(sigma) proportional to 1/sigma (uniform in log sigma), except that with A's and "
    "C's rotation noise unknown too, the translation scale and A's and C's rotation scales get a "
    "uniform prior on sigma (proper at zero).",
    "Intervals are equal-tailed 95 % credible intervals of the tangent coordinates around the "
    "estimate (X = X_hat exp(delta)), in degrees and millimetres.",
)


def _units(names):
    return np.array([DEG_PER_RAD if n.split(".")[1][0] == "w" else MM_PER_M for n in names])


def _corner(samples, names, title, max_points=4000):
    """A hand-written corner plot: histograms on the diagonal, 2-D histograms below."""
    from matplotlib import pyplot as plt

    k = samples.shape[1]
    x = samples[np.linspace(0, len(samples) - 1, min(len(samples), max_points)).astype(int)]
    fig, axes = plt.subplots(k, k, figsize=(1.05 * k + 0.6, 1.05 * k + 0.6))
    labels = [f"{n}\n[{'deg' if n.split('.')[1][0] == 'w' else 'mm'}]" for n in names]
    for i in range(k):
        for j in range(k):
            ax = axes[i, j]
            if j > i:
                ax.axis("off")
                continue
            if i == j:
                ax.hist(x[:, i], bins=30, color="tab:blue", histtype="stepfilled", alpha=0.7)
                ax.set_yticks([])
            else:
                ax.hist2d(x[:, j], x[:, i], bins=30, cmap="Blues")
            ax.tick_params(labelsize=5)
            if i == k - 1:
                ax.set_xlabel(labels[j], fontsize=6)
            else:
                ax.set_xticklabels([])
            if j == 0 and i > 0:
                ax.set_ylabel(labels[i], fontsize=6)
            elif j > 0:
                ax.set_yticklabels([])
    fig.suptitle(title, fontsize=9)
    fig.subplots_adjust(left=0.12, bottom=0.1, right=0.98, top=0.94, wspace=0.08, hspace=0.08)
    return _png(fig)


def _correlation(post):
    from matplotlib import pyplot as plt

    sd = np.sqrt(np.diag(post.cov))
    corr = post.cov / np.outer(sd, sd)
    fig, ax = plt.subplots(figsize=(6.2, 5.2))
    im = ax.imshow(corr, vmin=-1, vmax=1, cmap="RdBu_r")
    ax.set_xticks(range(18), post.names[:18], rotation=90, fontsize=6)
    ax.set_yticks(range(18), post.names[:18], fontsize=6)
    fig.colorbar(im, ax=ax, label="posterior correlation")
    ax.set_title("posterior correlation of the 18 coordinates", fontsize=9)
    fig.tight_layout()
    return _png(fig)


def _noise_choice(posterior: Posterior) -> str:
    """One sentence: which noise model the posterior used, and why."""
    sel = posterior.noise_selection or {}
    model = sel.get("model")
    if model is None or model == "given":
        return "Noise model: " + ("given by the user." if posterior.noise else posterior.mode + ".")
    unknown = "B's, A's and C's rotation" if model == "ABC" else "B's"
    why = f"requested {sel.get('requested')!r}"
    if sel.get("abc_score") is not None:
        why += f", score test for A and C noise {sel['abc_score']:.2f}"
        if sel.get("threshold") is not None:
            why += f" (threshold {sel['threshold']:.2f})"
    return f"Noise model {model}: {unknown} noise scales unknown and sampled ({why})."


def posterior_predictive(posterior: Posterior, data, draws=300, rng=None):
    """Observed and replicated RMS residuals (rotation rad, translation m) under posterior draws.

    For each draw :math:`\\theta_s` the observed discrepancy uses the data's residuals at
    :math:`\\theta_s`; the replicated one draws new residuals from the likelihood at
    :math:`\\theta_s` (its noise scales). Returns ``(observed (S, 2), replicated (S, 2))``.
    """
    rng = np.random.default_rng(rng)
    model = posterior.model(data)
    idx = np.linspace(0, len(posterior.samples) - 1, min(draws, len(posterior.samples))).astype(int)
    theta = posterior.samples[idx]
    if model.ndim == 20:
        theta = np.concatenate([theta, np.log(posterior.noise_samples[idx])], axis=1)
    elif model.ndim == 22:
        ns = posterior.noise_samples[idx]
        theta = np.concatenate([theta, np.log(ns[:, :1]), ns[:, 1:]], axis=1)
    r = model.residuals(theta)
    n = model.n  # every row of the likelihood (the joint and the paired held-still rows)
    obs = np.stack(
        [
            np.sqrt(np.mean(r[..., :3] ** 2, axis=(1, 2))),
            np.sqrt(np.mean(r[..., 3:] ** 2, axis=(1, 2))),
        ],
        -1,
    )
    z = rng.standard_normal((len(idx), n, 6))
    if model.mode == "fixed":
        rep = np.einsum("nij,snj->sni", np.linalg.inv(model._L), z)
    elif model.mode == "components":  # each draw's own covariances, Sigma_i(s)
        chol = np.linalg.cholesky(
            [model._components.covariances(v) for v in posterior.noise_samples[idx] ** 2]
        )
        rep = np.einsum("snij,snj->sni", chol, z)
    else:
        rep = z * np.repeat(posterior.noise_samples[idx], 3, axis=1)[:, None, :]
    rep = np.stack(
        [
            np.sqrt(np.mean(rep[..., :3] ** 2, axis=(1, 2))),
            np.sqrt(np.mean(rep[..., 3:] ** 2, axis=(1, 2))),
        ],
        -1,
    )
    return obs, rep


def _residual_plots(posterior, data):
    from matplotlib import pyplot as plt

    r = posterior.model(data).residuals_at_mode
    fig, axes = plt.subplots(2, 2, figsize=(11, 6))
    idx = np.arange(len(r))  # the joint rows, then the paired held-still rows
    axes[0, 0].plot(idx, np.linalg.norm(r[:, :3], axis=1) * DEG_PER_RAD, ".", ms=4)
    axes[0, 0].set_ylabel("rotation residual [deg]")
    axes[0, 1].plot(idx, np.linalg.norm(r[:, 3:], axis=1) * MM_PER_M, ".", ms=4, color="tab:orange")
    axes[0, 1].set_ylabel("translation residual [mm]")
    for ax in axes[0]:
        ax.set_xlabel(
            "measurement (joint rows, then held-still rows)" if len(r) > data.n else "measurement"
        )
        if len(r) > data.n:
            ax.axvline(data.n - 0.5, color="0.6", lw=0.8, ls="--")
    panels = (
        (axes[1, 0], slice(0, 3), "deg", DEG_PER_RAD),
        (axes[1, 1], slice(3, 6), "mm", MM_PER_M),
    )
    for ax, block, unit, f in panels:
        comp = r[:, block] * f
        ax.hist(comp.ravel(), bins=30, density=True, alpha=0.6, label="residual components")
        s = np.sqrt(np.mean(comp**2))
        g = np.linspace(-4 * s, 4 * s, 200)
        ax.plot(
            g,
            np.exp(-0.5 * (g / s) ** 2) / (s * np.sqrt(2 * np.pi)),
            "k",
            label=f"Gaussian, sd {s:.3g} {unit}",
        )
        ax.set_xlabel(f"tangent residual component [{unit}]")
        ax.legend(fontsize=7)
    fig.suptitle("residuals of B at the estimate", fontsize=9)
    fig.tight_layout()
    return _png(fig)


def _ppc_plot(obs, rep):
    from matplotlib import pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    out = []
    for k, (ax, unit, f) in enumerate(zip(axes, ("deg", "mm"), (DEG_PER_RAD, MM_PER_M))):
        o, r = obs[:, k] * f, rep[:, k] * f
        p = float(np.mean(r >= o))
        out.append(p)
        lim = [min(o.min(), r.min()), max(o.max(), r.max())]
        ax.plot(o, r, ".", ms=3, alpha=0.6)
        ax.plot(lim, lim, "k", lw=0.8)
        ax.set_xlabel(f"observed RMS {'rotation' if k == 0 else 'translation'} residual [{unit}]")
        ax.set_ylabel(f"replicated [{unit}]")
        ax.set_title(f"posterior predictive p = {p:.2f}", fontsize=9)
    fig.tight_layout()
    return _png(fig), out


def _budget_plot(posterior, data, budget):
    from matplotlib import pyplot as plt

    from .budget import predict_point
    from .posterior import draws_to_transforms

    w = budget.worst_pose
    S = len(posterior.samples)
    Ts = draws_to_transforms(
        posterior.estimate, posterior.samples[np.linspace(0, S - 1, min(S, 4000)).astype(int)]
    )
    pts = predict_point(*Ts, data.A[w : w + 1], data.C[w : w + 1], budget.target, budget.frame)[
        :, 0
    ]
    ref = predict_point(
        *(T[None] for T in posterior.estimate.transforms),
        data.A[w : w + 1],
        data.C[w : w + 1],
        budget.target,
        budget.frame,
    )[0, 0]
    e = np.linalg.norm(pts - ref, axis=1) * MM_PER_M
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    axes[0].hist(e, bins=40, alpha=0.7)
    axes[0].axvline(
        budget.calibration_95, color="k", ls="--", label=f"95 %: {budget.calibration_95:.3f} mm"
    )
    axes[0].set_xlabel(f"calibration error of the target at configuration {w} [mm]")
    axes[0].legend(fontsize=8)
    axes[1].plot(budget.per_pose[:, 0], ".", ms=4)
    axes[1].set_xlabel("configuration (measurement)")
    axes[1].set_ylabel("95 % radial bound [mm]")
    fig.tight_layout()
    return _png(fig)


def _more_data_section(posterior, data, budget):
    """ "What more data would buy": the target's 95 % bound against N, planned and random.

    The candidates are the measured configurations themselves, the prior the estimate and the
    noise the refiner's (:func:`relax.information.recorded_noise`): the curve says how many of
    these poses, chosen well, reach the bound, and how many a random choice needs.
    """
    from matplotlib import pyplot as plt

    from relax.information import recorded_noise

    from . import design

    est = posterior.estimate
    prior, noise = est.transforms, recorded_noise(data, est)
    crit = design.make_criterion("target", prior, (data.A, data.C), budget.target, budget.frame)
    parts = design.candidate_information(data.A, data.C, prior, noise)
    lo = min(data.n, max(6, data.n // 8))
    sizes = np.unique(np.linspace(lo, data.n, 6).astype(int))
    try:
        curve = design.learning_curve(parts, sizes, crit, subsets=30)
    except ValueError as exc:  # a subset of the data that cannot determine X, Y, Z
        return ["<h2>What more data would buy</h2>", f"<p>{html.escape(str(exc))}</p>"]
    rows = [
        (
            c["n"],
            f"{c['planned']['target_95_mm']:.4f}",
            f"{c['random']['target_95_mm']:.4f}",
            f"{c['planned']['target_rms_mm']:.4f}",
        )
        for c in curve
    ]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ns = [c["n"] for c in curve]
    ax.plot(ns, [c["planned"]["target_95_mm"] for c in curve], "o-", label="planned")
    ax.plot(ns, [c["random"]["target_95_mm"] for c in curve], "s--", label="random (median)")
    ax.set_xlabel("number of poses N")
    ax.set_ylabel("target 95 % bound [mm] (Cramér–Rao)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return [
        "<h2>What more data would buy</h2>",
        "<p>The target's 95 % radial bound by the Cramér–Rao covariance, pooled over the measured "
        "configurations, for N of the measured poses chosen by <code>axbycz plan</code> and for "
        "random N-subsets (median of 30), at the estimate and the refiner's noise.</p>",
        _table(["N", "planned 95 % [mm]", "random 95 % [mm]", "planned RMS [mm]"], rows),
        f"<img alt='what more data would buy' src='{_png(fig)}'>",
    ]


def _matrix_html(T):
    rows = [[f"{v:.6f}" for v in T[i, :3]] + [f"{MM_PER_M * T[i, 3]:.3f} mm"] for i in range(3)]
    return _table(["r1", "r2", "r3", "t"], rows)


_CSS = (
    "body{font-family:sans-serif;max-width:1150px;margin:1.5em auto;color:#222}\n"
    "h1{font-size:1.5em}h2{font-size:1.15em;border-bottom:1px solid #ccc;margin-top:1.6em}\n"
    "table{border-collapse:collapse;font-size:0.82em;margin:0.4em 0}"
    "td,th{border:1px solid #ccc;padding:2px 7px;text-align:right}\n"
    "th{background:#f0f0f0}img{max-width:100%}.warn{color:#a00;font-weight:bold}"
    ".small{font-size:0.85em;color:#555}\n"
    ".mats{display:flex;gap:1.5em;flex-wrap:wrap}"
)


def _verdict_html(verdict):
    """The banner a report opens with: the verdict and its reasons."""
    v = verdict["verdict"]
    reasons = "; ".join(verdict.get("reasons", []))
    text = f"Verdict: {v}" + (f" ({reasons})" if reasons else "")
    if v == "inconsistent":
        text = f"INCONSISTENT DATA: this estimate does not explain the measurements. {text}"
    cls = "warn" if v != "ok" else "small"
    return f"<p class='{cls}' id='verdict'><b>{html.escape(text)}</b></p>"


def write_report(
    posterior: Posterior,
    data,
    budget: Budget,
    out,
    title="Calibration report",
    source="",
    rng=None,
    verdict=None,
    checks=None,
) -> Path:
    """Write ``out/report.html`` (self-contained) and return its path.

    Parameters
    ----------
    posterior : Posterior
    data : CalibrationData
        The measurements the posterior was sampled from.
    budget : Budget
        From :func:`uncertainty.budget.accuracy_budget`.
    out : str or Path
        A folder (created if needed).
    title, source : str
        Heading and a note of the input file.
    rng : numpy.random.Generator or int or None
        For the posterior-predictive replicates.
    verdict : dict, optional
        :meth:`relax.quality.Verdict.to_dict` of the fit: the report opens with it (a banner
        that says not to use the estimate when it is ``inconsistent``).
    checks : tuple, optional
        ``(Validation or None, reason, GumBudget)`` from
        :func:`uncertainty.report_validation.report_checks`: the report then leads with the
        validation on held-out data and has the GUM budget after the accuracy budget.
    """
    if not isinstance(posterior, Posterior):
        raise ValueError(f"Expected `posterior` to be a Posterior, got {type(posterior).__name__}")
    if not isinstance(budget, Budget):
        raise ValueError(f"Expected `budget` to be a Budget, got {type(budget).__name__}")
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    f = _units(posterior.names[:18])
    parts = [_verdict_html(verdict)] if verdict is not None else []
    parts += [
        f"<h1>{html.escape(title)}</h1>",
        f"<p class='small'>{html.escape(source)} &middot; n = {data.n} joint measurements "
        f"&middot; generated {datetime.now(UTC):%Y-%m-%d %H:%M} UTC by axbycz</p>",
    ]
    for w in posterior.warnings:
        parts.append(f"<p class='warn'>Warning: {html.escape(w)}</p>")
    if checks is not None:  # predicted against achieved leads (uncertainty.report_validation)
        from .report_validation import validation_section

        parts += validation_section(checks[0], checks[1], rng=0 if rng is None else rng)
    parts.append("<h2>Estimates (maximum likelihood, the posterior's mode)</h2><div class='mats'>")
    for name, T in zip("XYZ", posterior.estimate.transforms):
        parts.append(f"<div><b>{name}</b>{_matrix_html(T)}</div>")
    parts.append("</div>")
    parts.append(f"<p>{html.escape(_noise_choice(posterior))}</p>")
    if posterior.noise_samples is not None:
        q = np.quantile(posterior.noise_samples, [0.025, 0.5, 0.975], axis=0)
        deg, mm = rad_to_deg(q[:, 0]), m_to_mm(q[:, 1])
        of = " (A, B and C together)" if q.shape[1] == 4 else ""
        parts.append(
            f"<p>Noise of B (estimated; median and 95 % interval): "
            f"rotation {deg[1]:.4f} deg [{deg[0]:.4f}, {deg[2]:.4f}], "
            f"translation{of} {mm[1]:.4f} mm "
            f"[{mm[0]:.4f}, {mm[2]:.4f}] per axis.</p>"
        )
        for col, name in ((2, "A (navigation robot)"), (3, "C (operation robot)")):
            if q.shape[1] > col:
                d = rad_to_deg(q[:, col])
                parts.append(
                    f"<p>Rotation noise of {name} (estimated): {d[1]:.4f} deg "
                    f"[{d[0]:.4f}, {d[2]:.4f}] per axis.</p>"
                )
    elif posterior.noise is not None:
        nz = posterior.noise
        sources = (("B", nz.B), ("A", nz.A), ("C", nz.C))
        txt = ", ".join(
            f"{k}: {rad_to_deg(v[0]):.4f} deg, {m_to_mm(v[1]):.4f} mm" for k, v in sources if v
        )
        parts.append(
            f"<p>Noise fixed by the user (per-axis standard deviations): {html.escape(txt)}.</p>"
        )
    parts.append("<h2>95 % credible intervals</h2>")
    lap_sd = np.sqrt(np.diag(posterior.laplace)) * f
    rows = [
        [
            i["name"],
            i["unit"],
            f"{i['mean']:+.4f}",
            f"{i['sd']:.4f}",
            f"{lap_sd[k]:.4f}",
            f"{i['lower']:+.4f}",
            f"{i['upper']:+.4f}",
        ]
        for k, i in enumerate(posterior.intervals())
    ]
    parts.append(
        _table(
            [
                "coordinate",
                "unit",
                "posterior mean",
                "posterior sd",
                "Laplace sd",
                "2.5 %",
                "97.5 %",
            ],
            rows,
        )
    )
    parts.append(
        "<p class='small'>Coordinates of the right perturbation X = X_hat exp(delta): "
        "w = rotation (about the transform's own axes), v = translation.</p>"
    )
    parts.append("<h2>Accuracy budget</h2>")
    target_mm = ", ".join(f"{v:.2f}" for v in m_to_mm(budget.target))
    parts.append(
        f"<p>Target point ({target_mm}) mm in frame "
        f"<b>{html.escape(budget.frame)}</b>: {html.escape(FRAMES[budget.frame])}; position in "
        f"the navigation robot's base {{B1}} at each of the {data.n} measured configurations "
        f"({budget.draws} posterior draws).</p>"
    )
    parts.append(
        _table(["term", "95 % bound [mm]"], [(lab, f"{v:.4f}") for lab, v in budget.rows()])
    )
    ax = budget.axis_95[budget.worst_pose]
    parts.append(
        _table(
            ["axis in {B1}", "2.5 % [mm]", "97.5 % [mm]"],
            [(a, f"{ax[k, 0]:+.4f}", f"{ax[k, 1]:+.4f}") for k, a in enumerate("xyz")],
        )
    )
    parts.append(
        "<p><b>Rule:</b> total = sqrt(calibration&sup2; + tracker&sup2; + robot&sup2;) "
        f"(root-sum-square) at the worst configuration ({budget.worst_pose}). Sources: tracker "
        f"{html.escape(budget.tracker_source)}; robot {html.escape(budget.robot_source)}.</p>"
    )
    parts.append(f"<img alt='budget' src='{_budget_plot(posterior, data, budget)}'>")
    if checks is not None:
        from .report_validation import gum_section

        parts += gum_section(checks[2])
    parts += _more_data_section(posterior, data, budget)
    fig, note = cell_section(posterior, data, budget)
    parts.append(f"<h2>The cell</h2><p>{html.escape(note)}</p>")
    parts.append(f"<img alt='the cell' src='{_png(fig)}'>")
    parts.append("<h2>Corner plots</h2>")
    for k, name in enumerate("XYZ"):
        block = posterior.samples[:, 6 * k : 6 * k + 6] * f[6 * k : 6 * k + 6]
        src = _corner(
            block, posterior.names[6 * k : 6 * k + 6], f"posterior of {name} (tangent coordinates)"
        )
        parts.append(f"<img alt='corner {name}' src='{src}'>")
    parts.append(f"<img alt='correlation' src='{_correlation(posterior)}'>")
    parts.append("<h2>Residuals</h2>")
    parts.append(f"<img alt='residuals' src='{_residual_plots(posterior, data)}'>")
    parts.append("<h2>Posterior predictive check</h2>")
    obs, rep = posterior_predictive(posterior, data, rng=rng)
    img, pvals = _ppc_plot(obs, rep)
    parts.append(
        "<p>RMS residuals of the data at posterior draws against replicated data sets drawn from "
        "the likelihood at the same draws; p-values near 0 or 1 flag misfit "
        f"(here {pvals[0]:.2f} rotation, {pvals[1]:.2f} translation).</p>"
    )
    parts.append(f"<img alt='posterior predictive' src='{img}'>")
    parts.append("<h2>Sampler diagnostics</h2>")
    diag = [
        ("sampler", f"emcee {__import__('emcee').__version__}, moves {posterior.moves}"),
        ("walkers", posterior.walkers),
        ("steps", posterior.steps),
        ("burn-in (steps)", posterior.burn),
        ("thinning", posterior.thin),
        ("draws kept", len(posterior.samples)),
        (
            "autocorrelation time, max / median (steps)",
            f"{posterior.tau.max():.2f} / {np.median(posterior.tau):.2f}",
        ),
        ("chain length / max tau", f"{posterior.steps / posterior.tau.max():.1f}"),
        ("acceptance fraction", f"{posterior.acceptance:.3f}"),
        ("effective samples (min)", f"{posterior.ess:.0f}"),
        ("converged (length > 50 tau, tau stable)", posterior.converged),
        ("noise scales", posterior.mode),
        ("wall time (s)", f"{posterior.wall_time:.2f}"),
    ]
    parts.append(_table(["quantity", "value"], diag))
    parts.append(
        _table(
            ["coordinate", "tau (steps)"],
            [(n, f"{t:.2f}") for n, t in zip(posterior.names, posterior.tau)],
        )
    )
    parts.append("<h2>Assumptions</h2><ul>")
    parts += [f"<li>{html.escape(a)}</li>" for a in MODEL_ASSUMPTIONS + tuple(budget.assumptions)]
    parts.append("</ul>")
    doc = (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>{html.escape(title)}</title>"
        f"<style>{_CSS}</style></head><body>{''.join(parts)}</body></html>"
    )
    path = out / "report.html"
    path.write_text(doc, encoding="utf-8")
    return path
