r"""Every closed chain on one engine: the chain model, its residual kernel, data and solvers.

A chain such as ``"A X B = Y C Z"``, ``"A X B = Y"`` (robot-world hand-eye), ``"A X = Y B"``,
``"A X = X B"`` or ``"A X B Y = Z C W D"`` names known streams and unknown transforms
(:class:`Chain`); :class:`ChainKernel` gives every chain's residuals and Jacobians from the one
factor list.
"""

from .kernel import ChainKernel
from .model import DEFAULT_CHAIN, Chain, Factor

__all__ = ["Chain", "ChainKernel", "Factor", "DEFAULT_CHAIN"]
