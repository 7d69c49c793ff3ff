r"""The Cramér–Rao bound and the Laplace approximation of any chain (:mod:`relax.chain`).

Parameters are the right perturbations of the chain's unknowns, 6 each (rotation first), in the
order of :attr:`relax.chain.Chain.unknowns`. With the residual
:math:`r_i = \log(S_i^{-1}\hat S_i)^\vee` at the measured stream S, its Jacobian :math:`J_i`
(:class:`relax.chain.ChainKernel`) and its covariance :math:`\Sigma_i` under per-stream noise
(:func:`relax.chain.problem.stream_covariances`: S's scales plus every other stream's reaching
the residual by adjoints), the Fisher information is

.. math::

    \mathcal I = \sum_i J_i^\top \Sigma_i^{-1} J_i ;

the Cramér–Rao bound is :math:`\mathcal I^{-1}` at the truth with the measured stream solved
noise-free from the others, the Laplace approximation the same at the ML estimate on the data.
For ``"A X B = Y C Z"`` this is :func:`uncertainty.laplace.cramer_rao_bound` (the same numbers,
a second implementation: ``tests/unit/uncertainty/test_chain_uncertainty.py``).
"""

from __future__ import annotations

import numpy as np

from relax.chain import Chain
from relax.chain.information import measurement_information, predicted_streams
from relax.noise import NoiseModel
from relax.units import m_to_mm, rad_to_deg

__all__ = [
    "parameter_names",
    "chain_noise",
    "chain_fisher_information",
    "chain_cramer_rao_bound",
    "chain_laplace_covariance",
    "noise_free_streams",
    "recorded_chain_noise",
    "as_chain",
    "chain_bound_report",
]

_COORDS = ("wx", "wy", "wz", "vx", "vy", "vz")


def as_chain(chain, streams=None) -> Chain:
    """``chain`` as a :class:`relax.chain.Chain` (a Chain is kept as it is, its measured stream
    included; an equation is parsed with the data's stream names)."""
    if isinstance(chain, Chain):
        return chain
    return Chain.parse(chain, streams=None if streams is None else list(streams))


def parameter_names(chain) -> tuple:
    """Names of the 6k coordinates (``"X.wx"``, ..., one block of six per unknown)."""
    chain = as_chain(chain)
    return tuple(f"{u}.{c}" for u in chain.unknowns for c in _COORDS)


def chain_noise(chain, noise) -> dict:
    """Per-stream scales ``{stream: (rotation [rad], translation [m])}`` of ``noise``.

    Parameters
    ----------
    chain : Chain
    noise : mapping of str to (float, float) or NoiseModel
        A :class:`relax.noise.NoiseModel` stands for the streams A, B, C (B measured).

    Raises
    ------
    ValueError
        Where the measured stream's scales are missing or not positive, or a stream is not the
        chain's.
    """
    if isinstance(noise, NoiseModel):
        noise = {"A": noise.A, "B": noise.B, "C": noise.C}
    if not isinstance(noise, dict):
        raise ValueError(
            f"Expected `noise` to be a dict of stream -> (rotation, translation) or a NoiseModel, "
            f"got {type(noise).__name__}"
        )
    out = {}
    for name, pair in noise.items():
        if pair is None:
            continue
        if name not in chain.streams:
            raise ValueError(
                f"Expected `noise` to name streams of {chain.equation!r} "
                f"({', '.join(chain.streams)}), got {name!r}"
            )
        pair = np.asarray(pair, dtype=float)
        if pair.shape != (2,) or not np.all(np.isfinite(pair)) or np.any(pair < 0):
            raise ValueError(
                f"Expected `noise[{name!r}]` to be (rotation [rad], translation [m]) >= 0, "
                f"got {noise[name]!r}"
            )
        out[name] = (float(pair[0]), float(pair[1]))
    S = chain.measured
    if S not in out or min(out[S]) <= 0:
        raise ValueError(
            f"Expected `noise` to give the measured stream {S!r} positive scales, got "
            f"{out.get(S)!r}"
        )
    return out


def chain_fisher_information(chain, streams, Ts, noise) -> np.ndarray:
    """Fisher information (6k, 6k) of a chain's residuals at the unknowns ``Ts`` (k, 4, 4).

    Parameters
    ----------
    chain : str or Chain
    streams : mapping of str to ndarray, shape (n, 4, 4)
        Every stream of the chain (the measured one included).
    Ts : ndarray, shape (k, 4, 4)
    noise : mapping of str to (float, float) or NoiseModel
        See :func:`chain_noise`.
    """
    chain = as_chain(chain, streams)
    scales = chain_noise(chain, noise)
    return measurement_information(chain, streams, np.asarray(Ts, dtype=float), scales).sum(0)


def _invert(info, chain, what):
    w = np.linalg.eigvalsh(info)
    if w[0] <= 1e-12 * w[-1]:
        cond = w[-1] / w[0] if w[0] > 0 else np.inf
        raise ValueError(
            f"Expected a positive definite Fisher information for the {what} of "
            f"{chain.equation!r}, got condition number {cond:.3g}: some coordinate of "
            f"{', '.join(chain.unknowns)} is not determined by these motions"
        )
    return np.linalg.inv(info)


def noise_free_streams(chain, streams, truth) -> dict:
    """``streams`` with the measured one replaced by the chain solved at ``truth`` (k, 4, 4)."""
    return predicted_streams(as_chain(chain), streams, truth)


def chain_cramer_rao_bound(chain, streams, truth, noise) -> np.ndarray:
    """Cramér–Rao bound (6k, 6k) of a chain's design at the true unknowns.

    Parameters
    ----------
    chain : str or Chain
    streams : mapping of str to ndarray, shape (n, 4, 4)
        The design: every stream but the measured one (a measured stream given is ignored:
        it is solved noise-free from the others at ``truth``).
    truth : ndarray, shape (k, 4, 4)
        The unknowns in the chain's order.
    noise : mapping of str to (float, float) or NoiseModel
    """
    chain = as_chain(chain)
    streams = noise_free_streams(chain, streams, truth)
    info = chain_fisher_information(chain, streams, truth, noise)
    return _invert(info, chain, "Cramér–Rao bound")


def chain_laplace_covariance(chain, data, estimate, noise=None) -> np.ndarray:
    """Laplace covariance (6k, 6k) around a chain's ML estimate on its data.

    Parameters
    ----------
    chain : str or Chain
    data : ChainData or mapping of str to ndarray
    estimate : relax.chain.ChainEstimate
    noise : mapping of str to (float, float) or NoiseModel, optional
        Default: the scales the refiner recorded (``estimate.diagnostics["noise"]``).
    """
    streams = dict(getattr(data, "streams", data))
    chain = as_chain(chain, streams)
    if noise is None:
        noise = recorded_chain_noise(estimate)
    return _invert(
        chain_fisher_information(chain, streams, estimate.transforms, noise),
        chain,
        "Laplace approximation",
    )


def recorded_chain_noise(estimate) -> dict:
    """The per-stream scales the chain refiner recorded, ``{stream: (rad, m)}``."""
    record = (estimate.diagnostics.get("noise") or {}).get("scales")
    if not record:
        raise ValueError(
            "Expected `estimate` to carry the refiner's noise scales "
            "(diagnostics['noise']['scales']); pass `noise`"
        )
    return {k: tuple(v) for k, v in record.items() if v is not None}


def chain_bound_report(chain, data, estimate, noise=None) -> dict:
    """The Cramér–Rao bound of a chain's design at an estimate, JSON-ready.

    The truth being unknown, the bound is evaluated at ``estimate`` with the measured knowns
    (the measured stream solved from them), as :func:`uncertainty.laplace.bound_report` does for
    A X B = Y C Z.

    Parameters
    ----------
    chain : str or Chain
    data : ChainData or mapping of str to ndarray, shape (n, 4, 4)
    estimate : relax.chain.ChainEstimate
    noise : mapping of str to (float, float), optional
        Default: the refiner's recorded scales.

    Returns
    -------
    dict
        ``chain``, ``covariance`` (6k x 6k nested lists, rad and m, order ``parameters``),
        ``parameters``, ``noise`` (rad, m per stream) and ``summary``: per unknown the expected
        squared errors and their square roots in degrees and millimetres.
    """
    streams = dict(getattr(data, "streams", data))
    chain = as_chain(chain, streams)
    noise = chain_noise(chain, recorded_chain_noise(estimate) if noise is None else noise)
    crb = chain_cramer_rao_bound(chain, streams, estimate.transforms, noise)
    summary = {}
    for k, name in enumerate(chain.unknowns):
        b = crb[6 * k : 6 * k + 6, 6 * k : 6 * k + 6]
        rot, trans = float(np.trace(b[:3, :3])), float(np.trace(b[3:, 3:]))
        summary[name] = {
            "rotation_sq_rad2": rot,
            "translation_sq_m2": trans,
            "rotation_rms_deg": float(rad_to_deg(np.sqrt(rot))),
            "translation_rms_mm": float(m_to_mm(np.sqrt(trans))),
        }
    return {
        "chain": chain.equation,
        "covariance": crb.tolist(),
        "parameters": list(parameter_names(chain)),
        "noise": {k: list(v) for k, v in noise.items()},
        "noise_units": "rad, m (per-axis standard deviations)",
        "summary": summary,
    }
