r"""The posterior over X, Y, Z, sampled with emcee.

Model (written out in ``docs/uncertainty.md``)
----------------------------------------------
Parameters are the 18 right-perturbation coordinates
:math:`\delta = (\delta_X, \delta_Y, \delta_Z)` around the refined estimate
:math:`(\bar X, \bar Y, \bar Z)`, :math:`X = \bar X\exp(\delta_X^\wedge)` and likewise,
in the order of :data:`uncertainty.laplace.PARAMETER_NAMES`, and, when the
noise of B is not given, its scales :math:`(\sigma_r, \sigma_t)` (rad, m).
The likelihood is Gaussian in B's tangent space,

.. math::

    r_i(\delta) = \log\big(B_i^{-1}(A_iX)^{-1} Y C_i Z\big)^\vee,\qquad
    r_i \sim \mathcal N(0, \Sigma_i),

with :math:`\Sigma_i` from :class:`relax.noise.NoiseModel` (B noise, plus A and
C noise propagated by adjoints, evaluated once at the refined estimate). The
prior on X, Y, Z is uniform with respect to the Haar measure of
:math:`SE(3)^3`, whose density in these coordinates is
:math:`\prod_T |\det J_r(\delta_T)|`. Unknown noise scales get the
scale-invariant prior :math:`p(\sigma) \propto 1/\sigma` (uniform in
:math:`\log\sigma`, bounded to :math:`[10^{-9}, 10^{3}]`). With B-only noise
they are integrated out in closed form,

.. math::

    p(\delta\mid\mathcal D) \propto J(\delta)\,
        S_r(\delta)^{-3n/2}\, S_t(\delta)^{-3n/2},\qquad
    S_r = \textstyle\sum_i |r_{i,\omega}|^2,\ S_t = \textstyle\sum_i |r_{i,v}|^2,

and drawn afterwards from their exact conditional,
:math:`\sigma_r^2\mid\delta \sim S_r/\chi^2_{3n}` (likewise :math:`\sigma_t`).

Sampling
--------
emcee's ensemble sampler (Foreman-Mackey et al. 2013,
https://doi.org/10.1086/670067) with a vectorised log-probability; walkers
start from the Laplace approximation. The default move mixes an independence
Metropolis–Hastings proposal drawn from the (inflated) Laplace Gaussian with
the differential-evolution moves of ter Braak (2006,
https://doi.org/10.1007/s11222-006-8769-1) and ter Braak & Vrugt (2008,
https://doi.org/10.1007/s11222-008-9104-9). Every move is an exact
Metropolis–Hastings kernel for the posterior above, so the Laplace Gaussian
only makes the sampler fast, never changes what it samples.
"""

from __future__ import annotations

import contextlib
import hashlib
import time
import warnings
from dataclasses import dataclass, field

import emcee
import numpy as np

from relax.calibrate import calibrate
from relax.data import CalibrationData
from relax.estimate import Estimate
from relax.noise import NoiseModel
from relax.refiner import estimate_noise_scales, refine
from relax.residuals import tangent_residuals
from relax.se3 import exp_se3, inverse_transform, log_se3
from relax.units import DEG_PER_RAD, MM_PER_M, m_to_mm, rad_to_deg

from .laplace import PARAMETER_NAMES, laplace_covariance

__all__ = [
    "Posterior",
    "PosteriorModel",
    "sample_posterior",
    "draws_to_transforms",
    "laplace_independence_move",
    "MOVES",
]

_LOG_SIGMA_BOUNDS = (np.log(1e-9), np.log(1e3))
#: Named move mixtures accepted by :func:`sample_posterior`.
MOVES = ("laplace-de", "de", "stretch")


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


def _top(T):
    """[vec(T[..., :3, :4]), 1] of shape (..., 13)."""
    top = T[..., :3, :4].reshape(T.shape[:-2] + (12,))
    return np.concatenate([top, np.ones(T.shape[:-2] + (1,))], axis=-1)


def _log_fast(R, t):
    r"""``log_se3`` of transforms given as (R, t), fast for rotation angles below 90°.

    Uses :math:`\theta = \operatorname{atan2}(\sin\theta, \cos\theta)` from the skew part and the
    trace (no quaternion branches), which is exact below 90°; the rare entries above that go
    through :func:`relax.se3.log_se3`. This is the sampler's hot path.
    """
    s = 0.5 * np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1
    )
    sn = np.sqrt(np.einsum("...i,...i->...", s, s))
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    th = np.arctan2(sn, c)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    f = np.where(small, 1.0 + th * th / 6.0, th / np.where(small, 1.0, sn))
    w = f[..., None] * s
    k = np.where(
        small,
        1.0 / 12.0 + th * th / 720.0,
        1.0 / ths**2 - (1.0 + c) / (2.0 * ths * np.where(small, 1.0, sn)),
    )
    wt = np.cross(w, t)
    v = t - 0.5 * wt + k[..., None] * np.cross(w, wt)
    out = np.concatenate([w, v], axis=-1)
    wide = c < 1e-6  # angles near or above 90°: the robust quaternion route
    if np.any(wide):
        T = np.zeros(R.shape[:-2] + (4, 4))
        T[..., :3, :3], T[..., :3, 3], T[..., 3, 3] = R, t, 1.0
        out[wide] = log_se3(T[wide])
    return out


def _log_haar(delta):
    r"""Log-density of the Haar measure of :math:`SE(3)^3` in right-perturbation coordinates, shape (K,).

    :math:`\det J_r(\xi) = \det J_r^{SO(3)}(\omega)^2 = \big(2(1-\cos\theta)/\theta^2\big)^2`.
    """
    th2 = np.sum(delta.reshape(-1, 3, 6)[:, :, :3] ** 2, axis=-1)
    th = np.sqrt(th2)
    small = th < 1e-3
    ths = np.where(small, 1.0, th)
    det = np.where(small, 1.0 - th2 / 12.0, 2.0 * (1.0 - np.cos(ths)) / ths**2)
    return 2.0 * np.sum(np.log(np.maximum(det, 1e-300)), axis=-1)


def _sums_of_squares(r):
    """(S_r, S_t) of residuals (K, n, 6) -> (K, 2)."""
    return np.stack(
        [
            np.einsum("kni,kni->k", r[..., :3], r[..., :3]),
            np.einsum("kni,kni->k", r[..., 3:], r[..., 3:]),
        ],
        -1,
    )


class PosteriorModel:
    """The log-posterior of ``(delta, [log sigma_r, log sigma_t])`` around an estimate.

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate
        The refined (maximum-likelihood) X, Y, Z: the origin of the tangent coordinates.
    noise : NoiseModel, optional
        Known noise (scales fixed). ``None``: B's scales are unknown (and A, C exact).
    sample_noise : bool
        With ``noise=None``: sample ``log sigma`` of B explicitly (dimension 20) instead of
        integrating it out in closed form (the two give the same posterior of ``delta``).

    Attributes
    ----------
    ndim : int
        18, or 20 with explicit noise scales.
    mode : str
        ``"fixed"``, ``"marginal"`` (scales integrated out) or ``"sampled"``.
    """

    def __init__(
        self,
        data: CalibrationData,
        estimate: Estimate,
        noise: NoiseModel | None = None,
        sample_noise: bool = False,
    ):
        if not isinstance(data, CalibrationData):
            raise ValueError(f"Expected `data` to be a CalibrationData, got {type(data).__name__}")
        if noise is not None and not isinstance(noise, NoiseModel):
            raise ValueError(
                f"Expected `noise` to be a NoiseModel or None, got {type(noise).__name__}"
            )
        if data.n < 4:
            raise ValueError(
                f"Expected at least 4 joint measurements for a posterior over X, Y, Z, got {data.n}"
            )
        self.data, self.estimate, self.noise = data, estimate, noise
        X, Y, Z = (np.asarray(T, dtype=float) for T in estimate.transforms)
        self.transforms = (X, Y, Z)
        n = self.n = data.n
        U = inverse_transform(data.A @ X) @ Y
        V = data.C @ Z
        self._K_left = _affine_left(inverse_transform(data.B))  # B_i^-1 E_X^-1
        self._K_mid = _affine_sandwich(U, V)  # U_i E_Y V_i
        r0, _, P = tangent_residuals(data.A, data.B, data.C, X, Y, Z, jacobian=False)
        self.residuals_at_mode = r0
        if noise is None:
            self.mode = "sampled" if sample_noise else "marginal"
        else:
            if sample_noise:
                raise ValueError(
                    "Expected `sample_noise=False` with a given `noise` (its scales are fixed)"
                )
            self.mode = "fixed"
            self._L = noise.whitening(data.A, X, Z, P)  # evaluated at the mode (first-order model)
            self._diag = np.diag(self._L[0]) if noise.b_only else None
        self.ndim = 20 if self.mode == "sampled" else 18
        self.names = PARAMETER_NAMES + (("log_sigma_r", "log_sigma_t") if self.ndim == 20 else ())
        self._dof = 3.0 * n

    # -- residuals -------------------------------------------------------------------------
    def residuals(self, delta):
        """Tangent residuals (K, n, 6) at parameter rows ``delta`` (K, >= 18)."""
        delta = np.asarray(delta, dtype=float)
        K = delta.shape[0]
        E = exp_se3(delta[:, :18].reshape(K, 3, 6))
        left = (_top(inverse_transform(E[:, 0])) @ self._K_left).reshape(K, self.n, 3, 4)
        mid = (_top(E[:, 1]) @ self._K_mid).reshape(K, self.n, 3, 4)
        RZ, tZ = E[:, 2, None, :3, :3], E[:, 2, None, :3, 3]
        # M = left * mid * E_Z, composed as (R, t) pairs
        R1 = left[..., :3] @ mid[..., :3]
        t1 = np.einsum("knij,knj->kni", left[..., :3], mid[..., 3]) + left[..., 3]
        R = R1 @ RZ
        t = np.einsum("knij,kj->kni", R1, tZ[:, 0]) + t1
        return _log_fast(R, t)

    # -- log-probability -------------------------------------------------------------------
    def log_prob(self, theta):
        """Log-posterior (up to a constant) of parameter rows ``theta`` (K, ndim) -> (K,)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if theta.shape[1] != self.ndim:
            raise ValueError(f"Expected `theta` to have shape (K, {self.ndim}), got {theta.shape}")
        r = self.residuals(theta)
        lp = _log_haar(theta[:, :18])
        if self.mode == "fixed":
            rw = r * self._diag if self._diag is not None else np.einsum("nij,knj->kni", self._L, r)
            lp = lp - 0.5 * np.einsum("kni,kni->k", rw, rw)
        elif self.mode == "marginal":
            lp = lp - 0.5 * self._dof * np.sum(np.log(_sums_of_squares(r)), axis=1)
        else:
            ls = theta[:, 18:20]
            inside = np.all((ls > _LOG_SIGMA_BOUNDS[0]) & (ls < _LOG_SIGMA_BOUNDS[1]), axis=1)
            ls = np.clip(ls, *_LOG_SIGMA_BOUNDS)
            S = _sums_of_squares(r)
            lp = lp - 0.5 * np.sum(S * np.exp(-2 * ls), axis=1) - self._dof * np.sum(ls, axis=1)
            lp = np.where(inside, lp, -np.inf)
        return np.where(np.isfinite(lp), lp, -np.inf)

    __call__ = log_prob

    def laplace(self):
        """Laplace approximation (mean (ndim,), covariance (ndim, ndim)) of this model at the mode."""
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

    def draw_noise(self, delta, rng):
        """Draws of (sigma_r, sigma_t) (K, 2) from their conditional given ``delta`` (marginal mode only)."""
        S = np.concatenate(
            [
                _sums_of_squares(self.residuals(delta[k : k + 256]))
                for k in range(0, len(delta), 256)
            ]
        )
        return np.sqrt(S / rng.chisquare(self._dof, size=S.shape))

    def fingerprint(self) -> str:
        """A hash of the data, the estimate and the model, to refuse resuming a different run."""
        h = hashlib.sha256()
        for a in (self.data.A, self.data.B, self.data.C, *self.transforms):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(f"{self.mode}{self.ndim}{self.noise!r}".encode())
        return h.hexdigest()[:32]


def laplace_independence_move(mean, cov, inflation=1.1):
    r"""An emcee move proposing from :math:`\mathcal N(\mu, c^2\Sigma)` independently of the walker.

    Independence Metropolis–Hastings (Tierney 1994, https://doi.org/10.1214/aos/1176325750):
    the acceptance ratio :math:`p(y)g(x)/(p(x)g(y))` keeps the posterior exact whatever
    the proposal; an inflated Gaussian has heavier tails than a near-Gaussian posterior,
    which keeps the kernel uniformly ergodic.

    Parameters
    ----------
    mean : ndarray, shape (d,)
    cov : ndarray, shape (d, d)
    inflation : float
        The scale factor ``c`` on the standard deviations.
    """
    mean = np.asarray(mean, dtype=float)
    L = np.linalg.cholesky(np.asarray(cov, dtype=float)) * inflation
    Li = np.linalg.inv(L)

    def logg(x):
        z = (x - mean) @ Li.T
        return -0.5 * np.sum(z * z, axis=-1)

    def proposal(coords, random):
        y = mean + random.randn(*coords.shape) @ L.T
        return y, logg(coords) - logg(y)

    return emcee.moves.MHMove(proposal, ndim=mean.size)


def _moves(name, mean, cov):
    if name == "laplace-de":
        # measured at n = 120 (docs/uncertainty.md): tau ~ 2.5 steps against ~8 at weight 0.5 or
        # inflation 1.2, and ~65 for DE alone; DE keeps the chain moving where Laplace is poor.
        return [
            (laplace_independence_move(mean, cov), 0.8),
            (emcee.moves.DEMove(), 0.16),
            (emcee.moves.DESnookerMove(), 0.04),
        ]
    if name == "de":
        return [(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)]
    if name == "stretch":
        return emcee.moves.StretchMove()
    raise ValueError(f"Expected `moves` to be one of {MOVES}, got {name!r}")


@dataclass(frozen=True, eq=False)
class Posterior:
    """Posterior draws of X, Y, Z and their diagnostics.

    Attributes
    ----------
    estimate : Estimate
        The refined estimate; the origin of the tangent coordinates.
    samples : ndarray, shape (S, 18)
        Draws of ``delta`` (burn-in discarded, thinned), order ``PARAMETER_NAMES``.
    noise_samples : ndarray, shape (S, 2) or None
        Draws of (sigma_r [rad], sigma_t [m]) when they were unknown.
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

    def model(self, data):
        """The :class:`PosteriorModel` these draws came from (for residuals and predictive checks)."""
        return PosteriorModel(data, self.estimate, self.noise, sample_noise=self.mode == "sampled")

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
        """JSON-ready summary: estimate, mean, covariance, intervals, diagnostics (units in key names)."""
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
        return out

    def to_arviz(self):
        """The draws as an ArviZ object (``arviz.from_dict``); needs the optional ``arviz`` package."""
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
        return (
            arviz.from_dict({"posterior": post})
            if _arviz_new(arviz)
            else arviz.from_dict(posterior=post)
        )


def draws_to_transforms(estimate, delta):
    """``(X exp(delta_X), Y exp(delta_Y), Z exp(delta_Z))`` for draws ``delta`` (S, 18): three (S, 4, 4)."""
    E = exp_se3(np.asarray(delta, dtype=float)[:, :18].reshape(-1, 3, 6))
    X, Y, Z = estimate.transforms
    return X @ E[:, 0], Y @ E[:, 1], Z @ E[:, 2]


def _arviz_new(arviz):
    return int(arviz.__version__.split(".")[0]) >= 1


def _one_blas_thread():
    """Limit BLAS to one thread while sampling, when threadpoolctl is installed.

    The log-probability multiplies many small matrices; OpenBLAS threads on them cost
    more than they give (measured 30x slower GEMM at 72 walkers on 2 busy cores).
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: set OPENBLAS_NUM_THREADS=1 instead
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


def _backend(path, model, walkers, resume):
    try:
        import h5py  # emcee's HDFBackend needs it too
    except ImportError as exc:
        raise ImportError(
            "An HDF5 backend needs the optional package h5py (pip install 'axbycz[hdf5]')"
        ) from exc

    backend = emcee.backends.HDFBackend(str(path), name="axbycz_posterior")
    fp = model.fingerprint()
    existing = 0
    try:
        existing = backend.iteration
    except (OSError, KeyError, AttributeError):
        existing = 0
    if existing and resume:
        with h5py.File(str(path), "r") as f:
            old = f["axbycz_posterior"].attrs.get("axbycz_fingerprint", "")
        if old != fp:
            raise ValueError(
                f"Expected the HDF5 chain in {str(path)!r} to belong to this data set and estimate; "
                "it does not (different data, estimate or noise model)"
            )
        return backend, existing
    if existing and not resume:
        raise ValueError(
            f"Refusing to overwrite the chain in {str(path)!r} (pass resume=True to continue it)"
        )
    backend.reset(walkers, model.ndim)
    with h5py.File(str(path), "a") as f:
        f["axbycz_posterior"].attrs["axbycz_fingerprint"] = fp
    return backend, 0


def sample_posterior(
    data: CalibrationData,
    estimate: Estimate | None = None,
    noise: NoiseModel | None = None,
    *,
    sample_noise: bool = False,
    walkers: int | None = None,
    moves: str = "laplace-de",
    tau_multiple: float = 50.0,
    max_steps: int = 20000,
    check_every: int = 100,
    min_ess: float = 0.0,
    rng=None,
    progress: bool = False,
    backend=None,
    resume: bool = False,
    init: str = "auto",
) -> Posterior:
    r"""Sample the posterior over X, Y, Z (and B's noise scales) with emcee.

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate, optional
        A starting estimate; default ``calibrate(data, init)``. It is refined under this
        posterior's own noise model (``noise``, or B's scales estimated), so that the origin
        of the tangent coordinates is the posterior's mode.
    noise : NoiseModel, optional
        Known noise (A and C terms allowed); ``None`` treats B's scales as unknown
        (integrated out, or sampled with ``sample_noise``) and A, C as exact.
    sample_noise : bool
        See :class:`PosteriorModel`.
    walkers : int, optional
        Even, at least (and by default) ``4 * ndim``.
    moves : {"laplace-de", "de", "stretch"}
        The emcee moves (see the module docstring).
    tau_multiple : float
        Stop once the chain is longer than this many autocorrelation times (and the
        estimate of tau changed by less than 10 % since the last check).
    max_steps : int
        The cap; reaching it without convergence gives a warning.
    check_every : int
        Steps between convergence checks.
    min_ess : float
        Also require at least this many effective samples.
    rng : numpy.random.Generator or int or None
    progress : bool
        emcee's progress bar (uses tqdm when installed).
    backend : str or path, optional
        An HDF5 file (needs h5py): the chain is saved as it runs, and ``resume=True``
        continues a saved chain of the same data and estimate.
    init : str
        Initializer used when ``estimate`` is None (default ``"auto"``, see
        :func:`relax.calibrate`; the choice is kept in ``estimate.diagnostics["init_choice"]``).

    Returns
    -------
    Posterior
    """
    with _one_blas_thread():
        return _run(
            data,
            estimate,
            noise,
            sample_noise,
            walkers,
            moves,
            tau_multiple,
            max_steps,
            check_every,
            min_ess,
            rng,
            progress,
            backend,
            resume,
            init,
        )


def _run(
    data,
    estimate,
    noise,
    sample_noise,
    walkers,
    moves,
    tau_multiple,
    max_steps,
    check_every,
    min_ess,
    rng,
    progress,
    backend,
    resume,
    init,
):
    if moves not in MOVES:
        raise ValueError(f"Expected `moves` to be one of {MOVES}, got {moves!r}")
    if not isinstance(data, CalibrationData):
        raise ValueError(f"Expected `data` to be a CalibrationData, got {type(data).__name__}")
    for name, val, low in (
        ("tau_multiple", tau_multiple, 1),
        ("max_steps", max_steps, 1),
        ("check_every", check_every, 1),
    ):
        if not np.isfinite(val) or val < low:
            raise ValueError(f"Expected `{name}` >= {low}, got {val!r}")
    rng = np.random.default_rng(rng)
    t0 = time.perf_counter()
    if noise is not None and not isinstance(noise, NoiseModel):
        raise ValueError(f"Expected `noise` to be a NoiseModel or None, got {type(noise).__name__}")
    refine_noise = "B" if noise is None else noise
    if estimate is None:
        estimate = calibrate(data, init=init, noise=noise)  # re-refined below under this model
    elif not isinstance(estimate, Estimate):
        raise ValueError(
            f"Expected `estimate` to be an Estimate or None, got {type(estimate).__name__}"
        )
    # The tangent origin must be this model's mode (the refiner's default may model other noise).
    choice = estimate.diagnostics.get("init_choice")
    estimate = refine(data, estimate, noise=refine_noise)
    if choice is not None:  # which initializer started it stays readable
        estimate = estimate.with_(diagnostics={**estimate.diagnostics, "init_choice": choice})
    model = PosteriorModel(data, estimate, noise, sample_noise=sample_noise)
    ndim = model.ndim
    walkers = 4 * ndim if walkers is None else int(walkers)
    if walkers < 4 * ndim or walkers % 2:
        raise ValueError(
            f"Expected `walkers` to be even and >= {4 * ndim} (4 x dimension), got {walkers}"
        )
    mean0, cov0 = model.laplace()
    sampler_backend, done = (
        (None, 0) if backend is None else _backend(backend, model, walkers, resume)
    )
    sampler = emcee.EnsembleSampler(
        walkers,
        ndim,
        model.log_prob,
        vectorize=True,
        moves=_moves(moves, mean0, cov0),
        backend=sampler_backend,
    )
    sampler.random_state = np.random.RandomState(rng.integers(2**31)).get_state()
    state = None if done else mean0 + rng.multivariate_normal(np.zeros(ndim), cov0, size=walkers)
    if done and sampler_backend.shape != (walkers, ndim):
        raise ValueError(
            f"Expected the saved chain to have {sampler_backend.shape[0]} walkers, got walkers={walkers}"
        )
    old_tau, tau, converged = np.inf, None, False
    while sampler.iteration < max_steps:
        steps = min(check_every, max_steps - sampler.iteration)
        state = sampler.run_mcmc(state, steps, progress=progress)
        tau = sampler.get_autocorr_time(tol=0)
        it = sampler.iteration
        ess = walkers * (it - 2 * np.max(tau)) / np.max(tau)
        if (
            it > tau_multiple * np.max(tau)
            and np.all(np.abs(old_tau - tau) < 0.1 * tau)
            and ess >= min_ess
        ):
            converged = True
            break
        old_tau = tau
    notes = []
    if not converged:
        length = sampler.iteration / np.max(tau)
        why = (
            f"{length:.1f} autocorrelation times (< {tau_multiple:g})"
            if length <= tau_multiple
            else f"{length:.1f} autocorrelation times but tau not yet stable"
            + (f" or ESS < {min_ess:g}" if min_ess > 0 else "")
        )
        msg = (
            f"emcee stopped at the cap of {max_steps} steps, {why}: the intervals are less reliable"
        )
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
        notes.append(msg)
    it = sampler.iteration
    burn = int(min(np.ceil(2 * np.max(tau)), it // 2))
    thin = max(1, int(0.5 * np.min(tau)))
    chain = sampler.get_chain(discard=burn, thin=thin, flat=True)
    logp = sampler.get_log_prob(discard=burn, thin=thin, flat=True)
    delta = chain[:, :18]
    if model.mode == "marginal":
        noise_samples = model.draw_noise(delta, rng)
    elif model.mode == "sampled":
        noise_samples = np.exp(chain[:, 18:20])
    else:
        noise_samples = None
    ess = float(walkers * (it - burn) / np.max(tau))
    return Posterior(
        estimate=estimate,
        samples=delta,
        noise_samples=noise_samples,
        mean=delta.mean(axis=0),
        cov=np.cov(delta, rowvar=False),
        laplace=cov0[:18, :18],
        tau=tau,
        acceptance=float(np.mean(sampler.acceptance_fraction)),
        ess=ess,
        steps=it,
        walkers=walkers,
        burn=burn,
        thin=thin,
        converged=converged,
        wall_time=time.perf_counter() - t0,
        mode=model.mode,
        moves=moves,
        names=model.names,
        warnings=tuple(notes),
        log_prob=logp,
        noise=noise,
    )
