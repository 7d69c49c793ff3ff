r"""Every closed chain on one engine: the chain model, its residual kernel, data and solvers.

A chain such as ``"A X B = Y C Z"``, ``"A X B = Y"`` (robot-world hand-eye), ``"A X = Y B"``,
``"A X = X B"`` or ``"A X B Y = Z C W D"`` names known streams and unknown transforms
(:class:`Chain`); :class:`ChainKernel` gives every chain's residuals and Jacobians from the one
factor list; :func:`calibrate_chain` (``relax.calibrate(data, chain=...)``) runs an initializer
that serves the chain and the shared ML refiner.
"""

from __future__ import annotations

from .._lazy import lazy_exports

# On first use: relax.residuals imports relax.chain.kernel, which must not import calibrate_chain
# (and the refiner that imports relax.residuals) with this package.
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "DEFAULT_CHAIN": "relax.chain.model",
        "Chain": "relax.chain.model",
        "Factor": "relax.chain.model",
        "ChainKernel": "relax.chain.kernel",
        "ChainData": "relax.chain.data",
        "ChainEstimate": "relax.chain.estimate",
        "calibrate_chain": "relax.chain.calibrate",
        "chain_data": "relax.chain.calibrate",
        "refine_chain": "relax.chain.calibrate",
    },
)

__all__ = [
    "Chain",
    "ChainData",
    "ChainEstimate",
    "ChainKernel",
    "Factor",
    "DEFAULT_CHAIN",
    "calibrate_chain",
    "chain_data",
    "refine_chain",
]
