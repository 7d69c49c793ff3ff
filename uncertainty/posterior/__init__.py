r"""The posterior over X, Y, Z, sampled with emcee: a small public facade.

The log-posterior is :class:`~uncertainty.posterior.model.PosteriorModel`
(``model.py``), the sampler with its moves and resumable HDF5 storage is
:func:`~uncertainty.posterior.sampler.sample_posterior` (``sampler.py``), and its
result, :class:`~uncertainty.posterior.result.Posterior` with its summaries, is in
``result.py``; all public names are importable from here.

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

from relax._lazy import lazy_exports

# On first use: uncertainty.budget reads Posterior alone, without the sampler and emcee.
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "PosteriorModel": "uncertainty.posterior.model",
        "Posterior": "uncertainty.posterior.result",
        "draws_to_transforms": "uncertainty.posterior.result",
        "MOVES": "uncertainty.posterior.sampler",
        "laplace_independence_move": "uncertainty.posterior.sampler",
        "sample_posterior": "uncertainty.posterior.sampler",
    },
)

__all__ = [
    "Posterior",
    "PosteriorModel",
    "sample_posterior",
    "draws_to_transforms",
    "laplace_independence_move",
    "MOVES",
]
