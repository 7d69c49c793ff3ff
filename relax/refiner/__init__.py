r"""The shared Levenberg–Marquardt refiner over (X, Y, Z) in SE(3)^3: a small public facade.

Objectives
----------
``"ml"`` (default)
    Maximum likelihood under :class:`relax.noise.NoiseModel` (see
    ``docs/noise-model.md``) over every row of
    :meth:`relax.data.CalibrationData.measurements` (the joint rows and the paired
    held-still rows): each residual
    :math:`r_i = \log(B_i^{-1}\hat B_i)^\vee` is whitened by its own
    covariance :math:`\Sigma_i`. Noise scales are given (a ``NoiseModel``) or
    estimated jointly with X, Y, Z (``noise="B"``, ``"ABC"`` or ``"auto"``, the
    default for ``noise=None``): B's per-axis rotation and translation scales
    are reset to their closed-form profiled values after every accepted step
    (:func:`estimate_noise_scales`), a majorize–minimize scheme for the profiled
    likelihood (below); ``"ABC"`` also estimates the rotation noise of A and C
    (the fixed point of :func:`relax.variance.fit_variance_components`, below);
    ``"auto"`` starts with B's and adds A's and C's when a score test at the
    fit finds them (:func:`relax.variance.component_score_test`, threshold
    :data:`ABC_SCORE_THRESHOLD`).
``"frobenius"``
    The unweighted residual :math:`A X B - Y C Z` (translations divided by
    ``length_scale``, metres), as most published refiners use.
``"two-stage"``
    The paper's section 2.3: rotations by LM on :math:`R_A R_X R_B - R_Y R_C R_Z`,
    then translations by the linear least squares of eqs. 22–24.

Solver
------
The parameters are right perturbations :math:`X \leftarrow X\exp(\delta_X^\wedge)`.
The default ``solver="manifold"`` re-bases the chart at every accepted
iterate, so the Jacobian is always the one of :func:`relax.residuals.tangent_residuals`
at :math:`\delta = 0` (no chart Jacobian), and takes Marquardt-damped
Gauss–Newton steps with Nielsen's damping update. It stops when the Newton
decrement :math:`g^\top H^{-1} g` (the squared length of the full Gauss–Newton
step in the metric of the information :math:`H = J^\top J`) falls below
``(1e-5)^2`` times the residual variance: for ``"ml"`` this is a step of less
than :math:`10^{-5}` standard deviations of the estimate. ``solver="scipy"``
keeps MINPACK's LM (:func:`scipy.optimize.least_squares`) with the chart
Jacobian and alternating outer passes for the scales, as the reference; the
two reach the same optimum (``tests/unit/relax/test_refine.py``) and the comparison of
their cost is in ``docs/noise-model.md``.

Profiled scales
---------------
Resetting B's scales to their profiled values after every accepted step is a majorize–minimize
scheme for the profiled likelihood (:mod:`relax.refiner.scales`).

A's and C's scales
------------------
With ``"ABC"`` the four variances of :data:`relax.variance.COMPONENTS` are
re-estimated after every accepted step by Newton steps of the restricted
likelihood (the equations :math:`Fs = q` of
:func:`relax.variance.fit_variance_components`; the Hessian includes how the
correction :math:`D_i = J_i H^{-1} J_i^\top` moves with the variances),
warm-started from the previous step's: the variances converge quadratically
while X, Y, Z converge at the rate the coupling :math:`K` leaves (a few per
cent per step at n = 120). Where a Newton step would move a variance by more
than 10%, Fisher scoring steps instead (robust from far), repeated at the same
X, Y, Z; smaller ones are followed by the weighting to first order,
:math:`W - W\,\Delta\Sigma\,W`, whose error vanishes at the fixed point.
``"auto"`` leaves the B-only fit for this one as soon as its remaining step
is below one standard error and the score test there exceeds twice its
threshold; below that, the test is taken at the B-only fit as before.

Far starts
----------
The tangent residuals' log map wraps at 180 degrees, so far from the optimum
the ``"ml"`` landscape has false minima; the chordal (Frobenius) landscape has
others. When the start's median residual rotation exceeds
:data:`FAR_START_DEG`, ``"ml"`` therefore also runs from the start's Frobenius
refinement and keeps the end with the smaller profiled negative
log-likelihood (``diagnostics["far_start"]``). On NAO halves the Kronecker
start is 50-175 degrees off; ML from it alone ended 89 degrees off the
common optimum on one of 12 splits, the two routes on none.

Layout
------
:mod:`~relax.refiner.problem`
    :class:`~relax.refiner.problem.Problem`, the interface the solvers are written against.
:mod:`~relax.refiner.tangent`, :mod:`~relax.refiner.frobenius`
    The ``"ml"`` problem; the ``"frobenius"`` and ``"two-stage"`` problems.
:mod:`~relax.refiner.weighting`, :mod:`~relax.refiner.scales`
    How the ``"ml"`` residuals are weighted; B's profiled scales.
:mod:`relax.variance`
    The variance components and their estimation (outside this package because
    :class:`relax.noise.NoiseModel` computes its covariances from them, and this package
    imports ``NoiseModel``).
:mod:`~relax.refiner.lm`, :mod:`~relax.refiner.minpack`
    The manifold LM (:class:`StopReason`) and the MINPACK reference.
:mod:`~relax.refiner.routes`
    :func:`refine`, the routes from a start and the far-start logic (a module not named
    ``refine``, which would be shadowed by the function of that name here).

References
----------
See :mod:`relax.refiner.lm` (damping update) and :mod:`relax.refiner.scales` (MM).
"""

from ..variance import (
    COMPONENTS,
    component_hessian,
    component_information,
    component_score_test,
    fit_variance_components,
    variance_components,
)
from .lm import StopReason
from .problem import Problem
from .routes import DEFAULT_NOISE, FAR_START_DEG, NOISE_ESTIMATES, OBJECTIVES, SOLVERS, refine
from .scales import estimate_noise_scales
from .tangent import ABC_SCORE_THRESHOLD

__all__ = [
    "refine",
    "OBJECTIVES",
    "SOLVERS",
    "NOISE_ESTIMATES",
    "DEFAULT_NOISE",
    "ABC_SCORE_THRESHOLD",
    "FAR_START_DEG",
    "estimate_noise_scales",
    "StopReason",
    "Problem",
    "COMPONENTS",
    "variance_components",
    "fit_variance_components",
    "component_score_test",
    "component_information",
    "component_hessian",
]
