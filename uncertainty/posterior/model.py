r"""The log-posterior of X, Y, Z (and B's noise scales) in right-perturbation coordinates.

The model is written out in :mod:`uncertainty.posterior` (and ``docs/uncertainty.md``):
Gaussian tangent residuals of B, the Haar prior of :math:`SE(3)^3`, and B's unknown noise
scales either integrated out in closed form or sampled. The residuals are evaluated for many
parameter rows at once, as emcee's vectorised walkers need.
"""

from __future__ import annotations

import hashlib

import numpy as np

from relax.contracts import noise_model
from relax.data import CalibrationData
from relax.estimate import Estimate
from relax.noise import NoiseModel
from relax.refiner import estimate_noise_scales
from relax.residuals import tangent_residuals
from relax.se3 import inverse_transform
from relax.variance import fit_variance_components, variance_components
from relax.variance.components import _model_variances

from ..laplace import PARAMETER_NAMES, laplace_covariance
from .components import NOISE_NAMES, ComponentLikelihood
from .integrated import integrated_laplace
from .kernel import WalkerResiduals

__all__ = ["PosteriorModel"]

_LOG_SIGMA_BOUNDS = (np.log(1e-9), np.log(1e3))
#: (measurement, walker) pairs evaluated at once by :meth:`PosteriorModel.log_prob`.
_CHUNK = 5400


def _affine_left(P):
    """(13, n*12) matrix K with ``vec(P_i T)[:3, :4] = [vec(T[:3,:4]), 1] @ K`` (row-major)."""
    n = P.shape[0]
    K = np.zeros((13, n, 3, 4))
    R, t = P[:, :3, :3], P[:, :3, 3]
    for a in range(3):
        for b in range(4):  # entry T[a, b] multiplies column a of R_P into column b
            K[4 * a + b, :, :, b] = R[:, :, a]
    K[12, :, :, 3] = t
    return K.reshape(13, n * 12)


def _affine_sandwich(U, V):
    """(13, n*12) matrix K with ``vec(U_i T V_i)[:3, :4] = [vec(T[:3,:4]), 1] @ K``."""
    n = U.shape[0]
    K = np.zeros((13, n, 3, 4))
    RU, tU, RV, tV = U[:, :3, :3], U[:, :3, 3], V[:, :3, :3], V[:, :3, 3]
    for a in range(3):
        for b in range(3):  # T[a, b]: rotation R_U[:, a] R_V[b, :], translation R_U[:, a] t_V[b]
            K[4 * a + b, :, :, :3] = RU[:, :, a, None] * RV[:, None, b, :]
            K[4 * a + b, :, :, 3] = RU[:, :, a] * tV[:, b, None]
        K[4 * a + 3, :, :, 3] = RU[:, :, a]  # T[a, 3]
    K[12, :, :, 3] = tU
    return K.reshape(13, n * 12)


def _log_haar(delta):
    r"""Log-density (K,) of the Haar measure of :math:`SE(3)^k` in right-perturbation coordinates
    ``delta`` (K, 6k) (k = 3 here; any chain's unknowns in :mod:`.chain`).

    :math:`\det J_r(\xi) = \det J_r^{SO(3)}(\omega)^2 = \big(2(1-\cos\theta)/\theta^2\big)^2`.
    """
    th2 = np.sum(delta.reshape(len(delta), -1, 6)[:, :, :3] ** 2, axis=-1)
    th = np.sqrt(th2)
    small = th < 1e-3
    ths = np.where(small, 1.0, th)
    det = np.where(small, 1.0 - th2 / 12.0, 2.0 * (1.0 - np.cos(ths)) / ths**2)
    return 2.0 * np.sum(np.log(np.maximum(det, 1e-300)), axis=-1)


def _sums_of_squares(r):
    """(S_r, S_t) of residuals given entry first, (6, n, K) -> (K, 2)."""
    return np.stack([np.sum(r[:3] * r[:3], axis=(0, 1)), np.sum(r[3:] * r[3:], axis=(0, 1))], -1)


class PosteriorModel:
    """The log-posterior of ``(delta, [log sigma_r, log sigma_t])`` around an estimate.

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate
        The refined (maximum-likelihood) X, Y, Z: the origin of the tangent coordinates.
    noise : NoiseModel or {"B", "ABC"}, optional
        Known noise (scales fixed). ``None`` or ``"B"``: B's scales are unknown (and A, C
        exact). ``"ABC"``: the four identifiable variance components of the ML refiner's
        ``noise="ABC"`` model are unknown and sampled (:mod:`.components`; dimension 22).
    sample_noise : bool
        With B's scales unknown: sample ``log sigma`` of B explicitly (dimension 20) instead of
        integrating it out in closed form (the two give the same posterior of ``delta``).

    Attributes
    ----------
    ndim : int
        18, 20 with B's explicit noise scales, 22 with A's and C's too.
    mode : str
        ``"fixed"``, ``"marginal"`` (B's scales integrated out), ``"sampled"`` (B's scales
        sampled) or ``"components"`` (B's, A's and C's sampled).
    """

    def __init__(
        self,
        data: CalibrationData,
        estimate: Estimate,
        noise: NoiseModel | str | None = None,
        sample_noise: bool = False,
    ):
        if not isinstance(data, CalibrationData):
            raise ValueError(f"Expected `data` to be a CalibrationData, got {type(data).__name__}")
        if noise == "B":
            noise = None
        if noise is not None and noise != "ABC" and not isinstance(noise, NoiseModel):
            raise ValueError(
                f"Expected `noise` to be a NoiseModel, 'B', 'ABC' or None, got {noise!r}"
            )
        # Every paired row measures A X B = Y C Z (relax.data), as in the ML refiner.
        data = data.as_measurements()
        if data.n < 4:
            raise ValueError(
                f"Expected at least 4 measurements (joint and paired held-still rows) for a "
                f"posterior over X, Y, Z, got {data.n}"
            )
        self.data, self.estimate, self.noise = data, estimate, noise
        X, Y, Z = (np.asarray(T, dtype=float) for T in estimate.transforms)
        self.transforms = (X, Y, Z)
        n = self.n = data.n
        U = inverse_transform(data.A @ X) @ Y
        V = data.C @ Z
        # B_i^-1 E_X^-1 and U_i E_Y V_i, linear in E_X^-1 and E_Y
        self._walkers = WalkerResiduals(
            _affine_left(inverse_transform(data.B)), _affine_sandwich(U, V)
        )
        r0, _, P = tangent_residuals(data.A, data.B, data.C, X, Y, Z, jacobian=False)
        self.residuals_at_mode = r0
        if noise is None:
            self.mode = "sampled" if sample_noise else "marginal"
        elif noise == "ABC":
            self.mode, self.noise = "components", None
            self._components = ComponentLikelihood.at(X, Z, P)
            self.variances_at_mode = _start_variances(data, estimate, r0, X, Z, P)
        else:
            if sample_noise:
                raise ValueError(
                    "Expected `sample_noise=False` with a given `noise` (its scales are fixed)"
                )
            self.mode = "fixed"
            self._L = noise.whitening(data.A, X, Z, P)  # evaluated at the mode (first-order model)
            self._diag = np.diag(self._L[0]) if noise.b_only else None
        self.ndim = {"sampled": 20, "components": 22}.get(self.mode, 18)
        self.names = PARAMETER_NAMES + {
            20: ("log_sigma_r", "log_sigma_t"),
            22: NOISE_NAMES,
        }.get(self.ndim, ())
        self._dof = 3.0 * n

    # -- residuals -------------------------------------------------------------------------
    def residuals(self, delta):
        """Tangent residuals (K, n, 6) at parameter rows ``delta`` (K, >= 18)."""
        return self._walkers(delta).transpose(2, 1, 0)

    # -- log-probability -------------------------------------------------------------------
    def log_prob(self, theta):
        """Log-posterior (up to a constant) of parameter rows ``theta`` (K, ndim) -> (K,)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if theta.shape[1] != self.ndim:
            raise ValueError(f"Expected `theta` to have shape (K, {self.ndim}), got {theta.shape}")
        # In chunks of about _CHUNK (measurement, walker) pairs: the working arrays then stay in
        # the cache (measured at n = 120: 75 us per walker in chunks of 44, 102 us all 88 at once).
        step = max(1, _CHUNK // self.n)
        if len(theta) > step:
            return np.concatenate(
                [self.log_prob(theta[k : k + step]) for k in range(0, len(theta), step)]
            )
        r = self._walkers(theta)  # (6, n, K): the sampler's layout (.kernel)
        lp = _log_haar(theta[:, :18])
        if self.mode == "fixed":
            if self._diag is not None:
                rw = r * self._diag[:, None, None]
            else:
                rw = np.einsum("nij,jnk->ink", self._L, r)
            lp = lp - 0.5 * np.sum(rw * rw, axis=(0, 1))
        elif self.mode == "marginal":
            lp = lp - 0.5 * self._dof * np.sum(np.log(_sums_of_squares(r)), axis=1)
        elif self.mode == "components":
            lp = lp + self._components_term(r, theta[:, 18:22])
        else:
            ls = theta[:, 18:20]
            inside = np.all((ls > _LOG_SIGMA_BOUNDS[0]) & (ls < _LOG_SIGMA_BOUNDS[1]), axis=1)
            ls = np.clip(ls, *_LOG_SIGMA_BOUNDS)
            S = _sums_of_squares(r)
            lp = lp - 0.5 * np.sum(S * np.exp(-2 * ls), axis=1) - self._dof * np.sum(ls, axis=1)
            lp = np.where(inside, lp, -np.inf)
        return np.where(np.isfinite(lp), lp, -np.inf)

    __call__ = log_prob

    def _components_term(self, r, coords):
        """Log-likelihood and log-prior of the scale coordinates (K, 4) (:mod:`.components`);
        residuals ``r`` entry first (6, n, K)."""
        sd = self.scales(coords)
        inside = (coords[:, 0] > _LOG_SIGMA_BOUNDS[0]) & np.all(sd < 1e3, axis=1)
        inside &= np.all(sd[:, 1:] > 0, axis=1)
        sd = np.where(inside[:, None], sd, 1.0)
        # every scale has the uniform prior on sigma: flat in the translation's and A's and C's
        # rotation coordinates (sigma itself), density sigma = e^u in B's rotation (u = log sigma).
        # Not 1/sigma for B's: C's (and A's) rotation noise can stand in for B's, so the
        # likelihood stays positive as B's scale goes to zero and 1/sigma left a plateau in u down
        # to the bound (components.py).
        ll = self._components.log_likelihood_entry_first(r, sd * sd) + coords[:, 0]
        return np.where(inside, ll, -np.inf)

    @property
    def component_likelihood(self) -> ComponentLikelihood | None:
        """The likelihood of the variance components (``"components"`` mode), else None."""
        return self._components if self.mode == "components" else None

    def scales(self, coords):
        """Standard deviations (K, 4) of :data:`relax.variance.COMPONENTS` from the sampled
        scale coordinates (K, 4) (``"components"`` mode, :data:`.components.NOISE_NAMES`)."""
        coords = np.asarray(coords, dtype=float)
        return np.concatenate([np.exp(coords[:, :1]), coords[:, 1:]], axis=1)

    def laplace(self):
        """Laplace approximation at the mode: mean (ndim,) and covariance (ndim, ndim)."""
        if self.mode == "components":
            return self._components_laplace()
        noise = (
            self.noise
            if self.mode == "fixed"
            else NoiseModel(B=estimate_noise_scales(self.residuals_at_mode))
        )
        cov = laplace_covariance(self.data, self.estimate, noise)
        mean = np.zeros(self.ndim)
        if self.ndim == 20:
            mean[18:] = np.log(noise.B)
            # sigma^2 | delta ~ S / chi^2_{3n}: var(log sigma) = var(log chi^2_k) / 4 ~ 1 / (2k)
            cov = np.block(
                [[cov, np.zeros((18, 2))], [np.zeros((2, 18)), np.eye(2) / (2 * self._dof)]]
            )
        return mean, cov

    def plug_in_noise(self) -> NoiseModel | None:
        """The noise model at the mode's variances (``"components"`` mode), else the given one.

        Translation noise of A, B and C is one component; it is written as B's.
        """
        if self.mode != "components":
            return self.noise
        return _components_noise(self.variances_at_mode)

    def _components_laplace(self):
        r"""Laplace approximation of the posterior with B's, A's and C's scales unknown.

        The scales are integrated out (:func:`.integrated.integrated_laplace`): the covariance
        of :math:`\delta` is the conditional inverse Fisher information averaged over the scales'
        Laplace-approximated marginal posterior, plus the spread of the conditional mode.
        """
        mean, cov, _ = integrated_laplace(self)
        return mean, cov

    def draw_noise(self, delta, rng):
        """Draws (K, 2) of (sigma_r, sigma_t) from their conditional given ``delta``.

        Marginal mode only (B's scales integrated out of the sampled posterior).
        """
        S = np.concatenate(
            [_sums_of_squares(self._walkers(delta[k : k + 256])) for k in range(0, len(delta), 256)]
        )
        return np.sqrt(S / rng.chisquare(self._dof, size=S.shape))

    def fingerprint(self) -> str:
        """A hash of the data, the estimate and the model, to refuse resuming a different run."""
        h = hashlib.sha256()
        for a in (self.data.A, self.data.B, self.data.C, *self.transforms):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(f"{self.mode}{self.ndim}{self.noise!r}".encode())
        return h.hexdigest()[:32]


def _components_noise(s) -> NoiseModel:
    """The :class:`NoiseModel` of variances (4,) of :data:`relax.variance.COMPONENTS`."""
    sd = np.sqrt(np.maximum(np.asarray(s, dtype=float), 0.0))
    return NoiseModel(B=(sd[0], sd[1]), A=(sd[2], 0.0), C=(sd[3], 0.0))


def _start_variances(data, estimate, r0, X, Z, P):
    """The variances (4,) at the mode: the refiner's, when it estimated A's and C's, else a fit."""
    recorded = noise_model(estimate)
    record = estimate.diagnostics.get("noise") or {}
    if recorded is not None and record.get("estimated_components") == "ABC":
        return _model_variances(recorded)
    return fit_variance_components(r0, variance_components(data.A, X, Z, P), iterations=20)
