r"""The variance components of the residual covariance, and everything that estimates them.

With the unit-variance covariances :math:`G_{k,i}` of :data:`COMPONENTS`
(:func:`variance_components`), each residual's covariance is
:math:`\Sigma_i(s) = \sum_k s_k G_{k,i}` (:class:`relax.noise.NoiseModel` for the
model behind it). Translation noise of A, B and C has exactly the same effect on the
residuals, so four variances are identifiable: B's rotation and translation (the latter
standing for all three sources) and the rotation of A and of C (``docs/noise-model.md``).

:mod:`~relax.variance.components`
    The components and their factors (what :meth:`relax.noise.NoiseModel.covariances` is
    computed from), what the scoring shares at one ``s``, and the public estimators
    (:func:`fit_variance_components`, :func:`component_score_test`,
    :func:`component_information`, :func:`component_hessian`).
:mod:`~relax.variance.steps`
    The refiner's variance steps between its iterates of X, Y, Z (:class:`VarianceFit`, for
    ``relax.refine(noise="ABC")``), with their floors and the coupling of the variances with
    X, Y, Z.

This package imports nothing of :mod:`relax.refiner` or :mod:`relax.noise`: ``NoiseModel``
computes its covariances from :mod:`~relax.variance.components`, and the refiner imports
``NoiseModel``.
"""

from .components import (
    COMPONENTS,
    component_hessian,
    component_information,
    component_score_test,
    fit_variance_components,
    variance_components,
)
from .steps import VarianceFit

__all__ = [
    "COMPONENTS",
    "variance_components",
    "fit_variance_components",
    "component_score_test",
    "component_information",
    "component_hessian",
    "VarianceFit",
]
