"""The result of sampling the posterior: draws of X, Y, Z, their summaries and diagnostics."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from relax.estimate import Estimate
from relax.noise import NoiseModel
from relax.se3 import exp_se3
from relax.units import DEG_PER_RAD, MM_PER_M, m_to_mm, rad_to_deg

from ..laplace import PARAMETER_NAMES
from .model import PosteriorModel

__all__ = ["Posterior", "draws_to_transforms"]


@dataclass(frozen=True, eq=False)
class Posterior:
    """Posterior draws of X, Y, Z and their diagnostics.

    Attributes
    ----------
    estimate : Estimate
        The refined estimate; the origin of the tangent coordinates.
    samples : ndarray, shape (S, 18)
        Draws of ``delta`` (burn-in discarded, thinned), order ``PARAMETER_NAMES``.
    noise_samples : ndarray, shape (S, 2), (S, 4) or None
        Draws of B's (sigma_r [rad], sigma_t [m]) when they were unknown, followed by A's and
        C's rotation sigma [rad] when those were too (``mode="components"``; sigma_t then stands
        for the translation noise of A, B and C together).
    mean : ndarray, shape (18,)
        Posterior mean of ``delta``.
    cov : ndarray, shape (18, 18)
        Posterior covariance of ``delta`` (rad, m).
    laplace : ndarray, shape (18, 18)
        The Laplace approximation at the estimate, for comparison.
    tau : ndarray, shape (ndim,)
        Integrated autocorrelation times (steps).
    acceptance : float
        Mean acceptance fraction over walkers.
    ess : float
        Smallest effective sample size over the parameters, ``walkers * (steps - burn) / tau``.
    """

    estimate: Estimate
    samples: np.ndarray
    noise_samples: np.ndarray | None
    mean: np.ndarray
    cov: np.ndarray
    laplace: np.ndarray
    tau: np.ndarray
    acceptance: float
    ess: float
    steps: int
    walkers: int
    burn: int
    thin: int
    converged: bool
    wall_time: float
    mode: str
    moves: str
    names: tuple = PARAMETER_NAMES
    warnings: tuple = ()
    log_prob: np.ndarray | None = None
    noise: NoiseModel | None = None
    extra: dict = field(default_factory=dict)
    noise_selection: dict | None = None

    def model(self, data):
        """The :class:`PosteriorModel` these draws came from (for residuals, predictive checks)."""
        noise = "ABC" if self.mode == "components" else self.noise
        return PosteriorModel(data, self.estimate, noise, sample_noise=self.mode == "sampled")

    @property
    def transforms(self):
        """Posterior draws ``(X, Y, Z)``, each of shape (S, 4, 4)."""
        return draws_to_transforms(self.estimate, self.samples)

    def intervals(self, level=0.95):
        """Equal-tailed credible intervals of each coordinate, in degrees (rotation) and mm.

        Returns
        -------
        list of dict
            One per coordinate: ``name``, ``unit``, ``mean``, ``sd``, ``lower``, ``upper``.
        """
        a = (1 - level) / 2
        lo, hi = np.quantile(self.samples, [a, 1 - a], axis=0)
        out = []
        for k, name in enumerate(self.names[:18]):
            f = DEG_PER_RAD if name.split(".")[1][0] == "w" else MM_PER_M
            unit = "deg" if f == DEG_PER_RAD else "mm"
            out.append(
                {
                    "name": name,
                    "unit": unit,
                    "mean": f * self.mean[k],
                    "sd": f * np.sqrt(self.cov[k, k]),
                    "lower": f * lo[k],
                    "upper": f * hi[k],
                }
            )
        return out

    def summary(self):
        """JSON-ready summary: estimate, mean, covariance, intervals, diagnostics.

        Units are in the key names (``wall_time_s``, ``sigma_rotation_deg``, ...).
        """
        out = {
            "X": self.estimate.X.tolist(),
            "Y": self.estimate.Y.tolist(),
            "Z": self.estimate.Z.tolist(),
            "parameter_names": list(self.names[:18]),
            "mean_delta": self.mean.tolist(),
            "cov_delta": self.cov.tolist(),
            "laplace_cov_delta": self.laplace.tolist(),
            "intervals_95": self.intervals(),
            "diagnostics": {
                "tau_steps": self.tau.tolist(),
                "acceptance_fraction": self.acceptance,
                "ess_min": self.ess,
                "steps": self.steps,
                "walkers": self.walkers,
                "burn": self.burn,
                "thin": self.thin,
                "draws": int(self.samples.shape[0]),
                "converged": self.converged,
                "wall_time_s": self.wall_time,
                "noise_mode": self.mode,
                "moves": self.moves,
                "warnings": list(self.warnings),
            },
        }
        if self.noise_samples is not None:
            q = np.quantile(self.noise_samples, [0.025, 0.5, 0.975], axis=0)
            out["noise_B"] = {
                "sigma_rotation_deg": rad_to_deg(q[:, 0]).tolist(),
                "sigma_translation_mm": m_to_mm(q[:, 1]).tolist(),
                "quantiles": [0.025, 0.5, 0.975],
            }
            if self.noise_samples.shape[1] == 4:
                out["noise_A"] = {"sigma_rotation_deg": rad_to_deg(q[:, 2]).tolist()}
                out["noise_C"] = {"sigma_rotation_deg": rad_to_deg(q[:, 3]).tolist()}
                out["noise_B"]["translation_is_of"] = "A, B and C together"
        if self.noise_selection is not None:
            out["noise_selection"] = self.noise_selection
        return out

    def to_arviz(self):
        """The draws as an ArviZ object (``arviz.from_dict``); needs the optional ``arviz``."""
        try:
            import arviz
        except ImportError as exc:  # optional dependency
            raise ImportError(
                "to_arviz needs the optional package arviz (pip install arviz)"
            ) from exc
        post = {
            name.replace(".", "_"): self.samples[None, :, k]
            for k, name in enumerate(self.names[:18])
        }
        if self.noise_samples is not None:
            post["sigma_r"], post["sigma_t"] = (
                self.noise_samples[None, :, 0],
                self.noise_samples[None, :, 1],
            )
            if self.noise_samples.shape[1] == 4:
                post["sigma_A_r"] = self.noise_samples[None, :, 2]
                post["sigma_C_r"] = self.noise_samples[None, :, 3]
        return (
            arviz.from_dict({"posterior": post})
            if _arviz_new(arviz)
            else arviz.from_dict(posterior=post)
        )


def draws_to_transforms(estimate, delta):
    """``(X exp(delta_X), Y exp(delta_Y), Z exp(delta_Z))`` for draws ``delta`` (S, 18).

    Returns three arrays of shape (S, 4, 4).
    """
    E = exp_se3(np.asarray(delta, dtype=float)[:, :18].reshape(-1, 3, 6))
    X, Y, Z = estimate.transforms
    return X @ E[:, 0], Y @ E[:, 1], Z @ E[:, 2]


def _arviz_new(arviz):
    return int(arviz.__version__.split(".")[0]) >= 1
