r"""The accuracy budget of any chain (:mod:`relax.chain`): posterior draws propagated to a point.

Both sides of a chain start in the same frame (the chain's base, e.g. the robot base of
``"A X B = Y"``). A target point :math:`p` given in the frame reached by a *prefix* of one side,
written as its factors (``frame="A X"``: the camera of eye-in-hand ``"A X B = Y"``, predicted
as :math:`A_i X p`; ``"Y"``: the calibration target, :math:`Y p`; ``"X"`` in ``"A X = X B"``:
the camera point in the flange, :math:`X p`), is predicted in the base through the knowns at
each measurement and the unknowns. For every posterior draw the error is the predicted point
minus its prediction at the estimate; the calibration term is the 0.95 quantile of its norm at
the worst measurement, with the Laplace covariance propagated linearly beside it (central
differences of the prediction, a cross-check). Tracker and robot terms are given bounds (data
sheets) combined by root-sum-square as in :mod:`uncertainty.budget`; the dual-robot chain's
frames (``T``, ``F2``, ``B2``, ``E``) and its estimated robot and tracker terms are
:func:`uncertainty.budget.accuracy_budget`.

A prefix without an unknown has no calibration error and is refused, as is a frame that is not
a prefix of either side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relax.chain import chain_data
from relax.se3 import exp_se3, inverse_transform
from relax.units import MM_PER_M

from .budget import ASSUMPTIONS, Budget, _error_figures, _radial_quantile_gaussian
from .chain_bound import as_chain

__all__ = ["ChainBudget", "chain_accuracy_budget", "chain_frames"]

#: What a chain's budget assumes (the dual-robot budget's, less its estimated robot terms).
CHAIN_ASSUMPTIONS = (
    "Calibration error: the spread of the point predicted through posterior draws of the "
    "chain's unknowns around its prediction at the estimate, at the measured streams; the "
    "known streams taken as exact at prediction time.",
    ASSUMPTIONS[1],
    "The posterior is conditional on the model: Gaussian noise in the measured stream's tangent "
    "space (plus other streams' noise where given), no outliers, a rigid, time-invariant chain.",
)


def chain_frames(chain) -> dict:
    """The frames a target point may be given in: ``{"A X": "...", ...}``, every prefix of either
    side that holds an unknown, with its prediction."""
    chain = as_chain(chain)
    out = {}
    for side in (chain.left, chain.right):
        for k in range(1, len(side) + 1):
            prefix = side[:k]
            if all(f.known for f in prefix):
                continue
            name = " ".join(map(str, prefix))
            out.setdefault(name, f"predicted as {' '.join(map(str, prefix))} p")
    return out


def _prefix(chain, frame):
    frames = chain_frames(chain)
    key = " ".join(str(frame).split())
    if key not in frames:
        raise ValueError(
            f"Expected `frame` to be a prefix of a side of {chain.equation!r} that holds an "
            f"unknown ({', '.join(repr(f) for f in frames)}), got {frame!r}"
        )
    for side in (chain.left, chain.right):
        names = [str(f) for f in side]
        k = len(key.split())
        if names[:k] == key.split():
            return side[:k]
    raise AssertionError(frame)  # chain_frames listed it


def _predict(prefix, chain, streams, Ts, p):
    """The point (S, n, 3) through ``prefix`` for unknowns ``Ts`` (S, k, 4, 4)."""
    S, n = Ts.shape[0], len(next(iter(streams.values())))
    q = np.broadcast_to(np.append(p, 1.0), (S, n, 4))
    for f in reversed(prefix):
        if f.known:
            T = np.asarray(streams[f.name], dtype=float)[None]
        else:
            T = Ts[:, chain.unknowns.index(f.name)][:, None]
        q = np.einsum(
            "snij,snj->sni",
            np.broadcast_to(inverse_transform(T) if f.inverted else T, (S, n, 4, 4)),
            q,
        )
    return q[..., :3]


@dataclass(frozen=True)
class ChainBudget(Budget):
    """An accuracy budget of a chain's target point (mm); :class:`uncertainty.budget.Budget`
    with the chain and the frame's prediction."""

    chain: str = ""
    meaning: str = ""

    @property
    def frame_meaning(self) -> str:
        return self.meaning

    def to_dict(self):
        return {"chain": self.chain, **super().to_dict()}


def chain_accuracy_budget(
    posterior,
    data,
    target,
    frame,
    tracker_95_mm=None,
    robot_95_mm=None,
    level=0.95,
    max_draws=4000,
    rng=None,
) -> ChainBudget:
    """Propagate a chain's posterior draws to a target point; add given tracker and robot bounds.

    Parameters
    ----------
    posterior : uncertainty.posterior.chain.ChainPosterior
    data : ChainData or mapping of str to ndarray, shape (n, 4, 4)
        The streams: the configurations the point is predicted at.
    target : array_like, shape (3,)
        The point in ``frame``, metres.
    frame : str
        A prefix of a side of the chain holding an unknown (:func:`chain_frames`), ``"A X"``.
    tracker_95_mm, robot_95_mm : float, optional
        Given 95 % radial bounds (mm) of the tracker and of the robot at use time; 0 if not
        given.
    level : float
    max_draws : int
    rng : numpy.random.Generator or int or None
        For the Monte Carlo of the linear cross-check.

    Returns
    -------
    ChainBudget
    """
    from .posterior.chain import ChainPosterior

    if not isinstance(posterior, ChainPosterior):
        raise ValueError(
            f"Expected `posterior` to be a ChainPosterior (uncertainty.posterior.chain), got "
            f"{type(posterior).__name__}"
        )
    data = chain_data(data)
    chain = as_chain(posterior.chain, data.streams)
    streams = data.require(chain)
    p = np.asarray(target, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"Expected `target` to be 3 finite coordinates in metres, got {target!r}")
    given = {}
    for name, value in (("tracker_95_mm", tracker_95_mm), ("robot_95_mm", robot_95_mm)):
        if value is not None and (not np.isfinite(value) or value < 0):
            raise ValueError(f"Expected `{name}` to be a finite number >= 0, got {value!r}")
        given[name] = 0.0 if value is None else float(value)
    if not 0 < level < 1:
        raise ValueError(f"Expected `level` in (0, 1), got {level!r}")
    prefix = _prefix(chain, frame)
    rng = np.random.default_rng(rng)
    S = len(posterior.samples)
    idx = np.linspace(0, S - 1, min(S, int(max_draws))).astype(int)
    T0 = np.asarray(posterior.estimate.transforms, dtype=float)
    delta = posterior.samples[idx]
    Ts = T0[None] @ exp_se3(delta.reshape(len(idx), -1, 6))
    ref = _predict(prefix, chain, streams, T0[None], p)[0]
    e = (_predict(prefix, chain, streams, Ts, p) - ref[None]) * MM_PER_M  # (S, n, 3)
    per_pose, axis, w = _error_figures(e, level)
    J = _point_jacobian(prefix, chain, {k: v[w : w + 1] for k, v in streams.items()}, T0, p)
    linear = _radial_quantile_gaussian(J @ posterior.laplace @ J.T, level, rng)
    calib = float(per_pose[w, 0])
    tracker, robot = given["tracker_95_mm"], given["robot_95_mm"]
    return ChainBudget(
        target=tuple(float(v) for v in p),
        frame=" ".join(map(str, prefix)),
        per_pose=per_pose,
        axis_95=axis,
        calibration_95=calib,
        median_calibration_95=float(np.median(per_pose[:, 0])),
        tracker_95=tracker,
        total_95=float(np.sqrt(calib**2 + tracker**2 + robot**2)),
        worst_pose=w,
        linear_95=linear,
        draws=len(idx),
        assumptions=CHAIN_ASSUMPTIONS,
        robot_95=robot,
        robot_source="given" if robot_95_mm is not None else "none given",
        tracker_source="given" if tracker_95_mm is not None else "none given",
        chain=chain.equation,
        meaning=chain_frames(chain)[" ".join(map(str, prefix))],
    )


def _point_jacobian(prefix, chain, streams, T0, p, h=1e-6):
    """Derivative (3, 6k) [mm per unit of delta] of the point at one measurement, by central
    differences (an implementation independent of the draws' propagation)."""
    k = chain.n_params
    d = np.eye(k) * h
    Ts = T0[None] @ exp_se3(np.concatenate([d, -d]).reshape(2 * k, -1, 6))
    q = _predict(prefix, chain, streams, Ts, p)[:, 0]
    return (q[:k] - q[k:]).T / (2 * h) * MM_PER_M
