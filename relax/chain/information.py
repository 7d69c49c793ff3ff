r"""The Fisher information of each measurement of a chain, for planning and bounds.

At unknowns :math:`T` and per-stream noise scales, measurement *i* contributes
:math:`\mathcal I_i = J_i^\top \Sigma_i^{-1} J_i` (6k x 6k), with :math:`J_i` the kernel's
Jacobian (:class:`relax.chain.ChainKernel`) and :math:`\Sigma_i` the residual covariance of
:func:`relax.chain.problem.stream_covariances`. For a pose not measured yet, the measured stream
is predicted from the others at :math:`T` (noise-free, as for the Cramér–Rao bound), so only the
other streams are needed (a candidate pool: robot configurations without the tracker's reading).
"""

from __future__ import annotations

import numpy as np

from .kernel import ChainKernel
from .problem import stream_covariances

__all__ = ["measurement_information", "predicted_streams"]


def predicted_streams(chain, streams, Ts) -> dict:
    """``streams`` with the measured one predicted from the others at ``Ts`` (k, 4, 4).

    Parameters
    ----------
    chain : relax.chain.Chain
    streams : mapping of str to ndarray, shape (n, 4, 4)
        Every stream of the chain but the measured one (which, if present, is replaced).
    """
    missing = [s for s in chain.streams if s != chain.measured and s not in streams]
    if missing:
        raise ValueError(
            f"Expected the streams {', '.join(s for s in chain.streams if s != chain.measured)} "
            f"of {chain.equation!r}, missing {', '.join(missing)}"
        )
    n = len(next(iter(streams.values())))
    full = {s: np.asarray(streams[s], dtype=float) for s in chain.streams if s != chain.measured}
    full[chain.measured] = np.broadcast_to(np.eye(4), (n, 4, 4))
    full[chain.measured] = ChainKernel(chain, full).predict(np.asarray(Ts, dtype=float))
    return full


def measurement_information(chain, streams, Ts, scales) -> np.ndarray:
    """Per-measurement Fisher information (n, 6k, 6k) at ``Ts``.

    Parameters
    ----------
    chain : relax.chain.Chain
    streams : mapping of str to ndarray, shape (n, 4, 4)
        Every stream of the chain (:func:`predicted_streams` for poses not measured yet).
    Ts : ndarray, shape (k, 4, 4)
        The unknowns, in the chain's order.
    scales : mapping of str to (float, float)
        Per-stream noise (rad, m per axis); the measured stream's required, others optional.
    """
    if scales.get(chain.measured) is None:
        raise ValueError(
            f"Expected the noise of the measured stream {chain.measured!r} in `scales`, got "
            f"{sorted(scales)}"
        )
    Ts = np.asarray(Ts, dtype=float)
    kernel = ChainKernel(chain, streams)
    J = kernel.evaluate(Ts)[1]
    W = np.linalg.inv(stream_covariances(kernel, Ts, streams, dict(scales)))
    return np.einsum("nip,nij,njq->npq", J, W, J)
