r"""Every closed chain on one engine: the chain model, its residual kernel, data and solvers.

A chain such as ``"A X B = Y C Z"``, ``"A X B = Y"`` (robot-world hand-eye), ``"A X = Y B"``,
``"A X = X B"`` or ``"A X B Y = Z C W D"`` names known streams and unknown transforms
(:class:`Chain`); :class:`ChainKernel` gives every chain's residuals and Jacobians from the one
factor list; :func:`calibrate_chain` (``relax.calibrate(data, chain=...)``) runs an initializer
that serves the chain and the shared ML refiner.
"""

from .model import DEFAULT_CHAIN, Chain, Factor  # noqa: I001 (the model first: the registry reads it)
from .kernel import ChainKernel
from .data import ChainData
from .estimate import ChainEstimate
from .calibrate import calibrate_chain, chain_data, refine_chain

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
