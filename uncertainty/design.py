r"""Experiment design for A X B = Y C Z: which candidate poses to measure.

Each candidate configuration :math:`(A_i, C_i)` contributes a Fisher information
:math:`\mathcal I_i` (18x18, :func:`relax.information.fisher_contributions`) at a prior
X, Y, Z under a :class:`~relax.noise.NoiseModel`; a design :math:`w` (0/1 per candidate, or
relaxed to :math:`0 \le w_i \le 1`) has :math:`\mathcal I(w) = \mathcal I_0 + \sum_i w_i
\mathcal I_i`, with :math:`\mathcal I_0` the information of data already measured. Its
Cramér–Rao covariance is :math:`\mathcal I(w)^{-1}` (:mod:`uncertainty.laplace`). Criteria,
each minimised:

==========  ==========================================================================
``d``       :math:`-\log\det \mathcal I(w)` (D-optimal)
``a``       :math:`\operatorname{tr} \mathcal I(w)^{-1}`, rad^2 and m^2 (A-optimal)
``target``  :math:`\frac1{|U|}\sum_{u\in U} \operatorname{tr}(G_u \mathcal I(w)^{-1} G_u^\top)`,
            the mean squared error (m^2) of a target point predicted through X, Y, Z at the
            *use* configurations U (:func:`uncertainty.budget.point_jacobian` gives
            :math:`G_u`, 3x18)
==========  ==========================================================================

``a`` and ``target`` are both :math:`\operatorname{tr}(F\mathcal I^{-1}F^\top)` (F the identity,
or a square root of :math:`\frac1{|U|}\sum G_u^\top G_u`), a matrix-fractional function. Over the
relaxed designs every criterion is convex, so the relaxation (cvxpy, Clarabel) has a global
optimum; any N poses are a feasible point of it, so its optimum bounds what they can reach. The
bound reported is not the solver's word: convexity gives, at the relaxed solution :math:`w^*`,

.. math:: f(w) \ge f(w^*) + \nabla f(w^*)^\top (w - w^*) \quad\text{for every } w,

and the right-hand side's minimum over the relaxed set (the N smallest gradient entries) is a
lower bound recomputed from :math:`w^*` alone. The relaxed design is rounded (its N largest
weights), improved by exchanges (Fedorov: swap a chosen pose for an unchosen one while the
criterion decreases), and put in measuring order (greedy within the chosen set, so a session
stopped early still has a good design). Greedy selection is the fall-back when the relaxation
fails.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from relax.information import fisher_contributions, fisher_information
from relax.noise import NoiseModel
from relax.residuals import predict_B
from relax.units import m_to_mm

from .budget import FRAMES, point_jacobian
from .laplace import PARAMETER_NAMES

__all__ = [
    "CRITERIA",
    "Criterion",
    "Design",
    "candidate_information",
    "make_criterion",
    "design_figures",
    "plan",
    "random_figures",
    "check_determined",
    "information_of",
    "learning_curve",
]

#: The criteria by name.
CRITERIA = {
    "target": "mean squared error of a target point over the use configurations (m^2)",
    "d": "-log det of the Fisher information (D-optimal)",
    "a": "trace of the X, Y, Z Cramér–Rao covariance, rad^2 and m^2 (A-optimal)",
}

_RANK_TOL = 1e-10  # eigenvalue / largest eigenvalue below which a direction is undetermined


def candidate_information(A, C, prior, noise: NoiseModel) -> np.ndarray:
    """Fisher information (n, 18, 18) of each candidate (A_i, C_i) at the prior X, Y, Z.

    Noise-free B is predicted from the prior, as for the Cramér–Rao bound.
    """
    X, Y, Z = (np.asarray(T, dtype=float) for T in prior)
    return fisher_contributions(A, predict_B(A, C, X, Y, Z), C, X, Y, Z, noise)


@dataclass(frozen=True)
class Criterion:
    """A design criterion: ``kind`` 'logdet' (d) or 'frac' (a, target, with ``F`` (r, 18)).

    ``use_jacobians`` (u, 3, 18) are kept for the target's per-configuration figures.
    """

    name: str
    F: np.ndarray | None = None
    use_jacobians: np.ndarray | None = None

    def values(self, info) -> np.ndarray:
        """The criterion at informations (..., 18, 18); inf where one is singular."""
        try:  # Cholesky is 3-4x cheaper than eigh; any singular one falls back to eigh
            L = np.linalg.cholesky(info)
            d = np.diagonal(L, axis1=-2, axis2=-1)
            if np.all(d**2 > _RANK_TOL * np.max(d, axis=-1, keepdims=True) ** 2):
                if self.F is None:
                    return -2 * np.sum(np.log(d), axis=-1)
                Y = np.linalg.solve(
                    L, np.broadcast_to(self.F.T, (*info.shape[:-2], *self.F.T.shape))
                )
                return np.sum(Y**2, axis=(-2, -1))
        except np.linalg.LinAlgError:
            pass
        lam, V = np.linalg.eigh(info)
        ok = lam[..., 0] > _RANK_TOL * lam[..., -1]
        safe = np.where(ok[..., None], lam, 1.0)
        if self.F is None:
            out = -np.sum(np.log(safe), axis=-1)
        else:
            FV = self.F @ V  # (..., r, 18): F projected on the eigenvectors
            out = np.sum(np.sum(FV**2, axis=-2) / safe, axis=-1)
        return np.where(ok, out, np.inf)

    def value(self, info) -> float:
        return float(self.values(info))

    def gradient(self, info, contributions) -> np.ndarray:
        """Derivative (n,) of the criterion with respect to each candidate's weight."""
        inv = np.linalg.inv(info)
        G = inv if self.F is None else inv @ self.F.T @ self.F @ inv
        return -np.einsum("nij,ij->n", contributions, G)


def make_criterion(name, prior=None, use=None, target=None, frame="T", n_params=18) -> Criterion:
    """The criterion ``name`` (see :data:`CRITERIA`).

    Parameters
    ----------
    name : {'target', 'd', 'a'}
    prior : (X, Y, Z), required for 'target'
    use : (A, C) stacks (u, 4, 4), required for 'target': the use configurations
    target : (3,) metres, the point in ``frame`` (required for 'target')
    frame : str, one of :data:`uncertainty.budget.FRAMES`
    n_params : int
        The parameters of 'a' (18 for X, Y, Z; 6 per unknown of another chain).
    """
    if name not in CRITERIA:
        raise ValueError(f"Expected `criterion` to be one of {tuple(CRITERIA)}, got {name!r}")
    if name == "d":
        return Criterion("d")
    if name == "a":
        return Criterion("a", F=np.eye(n_params))
    if frame not in FRAMES:
        raise ValueError(f"Expected `frame` to be one of {tuple(FRAMES)}, got {frame!r}")
    if target is None or use is None or prior is None:
        raise ValueError("Expected `target`, `use` and `prior` for the 'target' criterion")
    G = point_jacobian(*prior, use[0], use[1], target, frame)  # (u, 3, 18)
    M = np.einsum("uki,ukj->ij", G, G) / len(G)
    lam, V = np.linalg.eigh(M)
    keep = lam > 1e-14 * lam[-1]
    F = (V[:, keep] * np.sqrt(lam[keep])).T  # F^T F = M, rank r <= 18
    return Criterion("target", F=F, use_jacobians=G)


def check_determined(info, what="the candidates", names=PARAMETER_NAMES, unknowns="X, Y, Z"):
    """Raise a ValueError naming the undetermined coordinates if ``info`` (p, p) is singular
    (``names`` of its p coordinates, ``unknowns`` named in the message)."""
    lam, V = np.linalg.eigh(info)
    null = lam <= _RANK_TOL * max(lam[-1], 1e-300)
    if not null.any():
        return
    weight = np.sum(V[:, null] ** 2, axis=1)
    names = [names[k] for k in np.argsort(weight)[::-1][:4] if weight[k] > 1e-3]
    raise ValueError(
        f"Expected {what} to determine {unknowns}, got {int(null.sum())} undetermined "
        f"direction(s), mostly {', '.join(names)} (rotation w*, translation v*)"
    )


def _quantile_draws(rng=0, draws=2000):
    return np.random.default_rng(rng).standard_normal((draws, 3)) ** 2


def _lerp_quantile(a, b, n, q):
    """np.quantile's default ('linear') interpolation between the order statistics ``a`` and
    ``b`` at ``floor(q (n - 1))`` and the next of ``n`` values, operation for operation (so the
    same to the bit; tests/unit/uncertainty/test_design.py checks it against np.quantile)."""
    virtual = (n - 1) * q
    gamma = virtual - np.floor(virtual)
    d = b - a
    return b - d * (1 - gamma) if gamma >= 0.5 else a + d * gamma


def _pooled_quantile(draws, lam, q, block=64):
    """``np.quantile(draws @ lam.T, q)`` (all draws of all configurations pooled), the same to
    the bit, without the (draws, u) array.

    The two order statistics np.quantile interpolates are selected among the values inside a
    bracket taken from a subsample; the values below it are counted, a block of configurations
    at a time (each block's draws stay in the cache: at 2000 draws x 600 configurations, the
    whole array is 10 MB). Where the bracket misses them, np.quantile itself.
    """
    n = draws.shape[0] * lam.shape[0]
    k = int(np.floor((n - 1) * q))
    if n < 20000 or not 0 <= k < n - 1:
        return float(np.quantile(draws @ lam.T, q))
    # every configuration, every 16th draw: the configurations differ far more than the draws
    lo, hi = np.quantile(draws[::16] @ lam.T, [max(q - 0.02, 0.0), min(q + 0.02, 1.0)])
    below, inside = 0, []
    for j in range(0, lam.shape[0], block):
        sq = draws @ lam[j : j + block].T
        low = sq < lo
        below += int(np.count_nonzero(low))
        inside.append(sq[(sq <= hi) ^ low])  # lo <= sq <= hi
    inside = np.concatenate(inside)
    i = k - below
    if i < 0 or i + 1 >= inside.size:
        return float(np.quantile(draws @ lam.T, q))
    a, b = np.partition(inside, [i, i + 1])[[i, i + 1]]
    return float(_lerp_quantile(a, b, n, q))


def _worst_quantile(draws, lam, q):
    """The largest column quantile ``np.quantile(draws @ lam.T, q, axis=0).max()`` (draws >= 0),
    computed over the columns that no other dominates.

    A column whose eigenvalues ``lam`` (u, 3) are all at most another's has every draw, and so
    every quantile, at most that column's: it cannot be the largest.
    """
    # first those dominated by one of the 8 largest (by trace): most are, for a few comparisons
    top = lam[np.argsort(lam.sum(axis=1))[-8:]]
    below = np.all(lam[None] <= top[:, None], axis=-1) & np.any(lam[None] < top[:, None], axis=-1)
    lam = lam[~np.any(below, axis=0)]
    l0, l1, l2 = (lam[:, k] for k in range(3))
    # ge[i, j]: i at least j throughout (three 2-D comparisons: a reduction over an axis of 3 costs
    # ten times as much)
    ge = (l0[:, None] >= l0) & (l1[:, None] >= l1) & (l2[:, None] >= l2)
    keep = ~np.any(ge & ~ge.T, axis=0)  # not below another column somewhere and nowhere above
    return float(np.quantile(draws @ lam[keep].T, q, axis=0).max())


def design_figures(info, criterion: Criterion, level=0.95) -> dict:
    """The figures of a design with Fisher information ``info`` (18, 18).

    Returns
    -------
    dict
        ``criterion`` (its value; for 'd' the log det itself, larger is better), and for a
        target criterion ``target_rms_mm`` (over the use configurations), ``target_95_mm`` (the
        0.95 quantile of the tip error's norm pooled over them) and ``target_worst_95_mm`` (the
        largest per-configuration 0.95 quantile), by the Cramér–Rao covariance.
    """
    value = criterion.value(info)
    out = {"criterion": -value if criterion.name == "d" else value}
    G = criterion.use_jacobians
    if G is None:
        return out
    if not np.isfinite(value):
        return {
            **out,
            "target_rms_mm": np.inf,
            "target_95_mm": np.inf,
            "target_worst_95_mm": np.inf,
        }
    S = G @ np.linalg.inv(info) @ G.transpose(0, 2, 1)  # (u, 3, 3) tip covariances
    lam = np.clip(np.linalg.eigvalsh(S), 0.0, None)
    # |e|^2 = sum_k lam_k z_k^2: fixed chi-square draws make the quantiles reproducible.
    draws = _quantile_draws()
    return {
        **out,
        "target_rms_mm": float(m_to_mm(np.sqrt(np.mean(np.trace(S, axis1=1, axis2=2))))),
        "target_95_mm": float(m_to_mm(np.sqrt(_pooled_quantile(draws, lam, level)))),
        "target_worst_95_mm": float(m_to_mm(np.sqrt(_worst_quantile(draws, lam, level)))),
    }


@dataclass(frozen=True)
class Design:
    """A chosen set of candidates and what it is predicted to reach.

    Attributes
    ----------
    selected : ndarray of int, shape (N,)
        Row indices into the candidates, in measuring order.
    value : float
        The criterion at the chosen design (minimised; for 'd', -log det).
    bound : float
        A certified lower bound on the criterion of any N candidates (with the data already
        measured), or -inf when the relaxation did not run.
    method : str
        'relaxation+exchange' or 'greedy+exchange'.
    weights : ndarray, shape (n,) or None
        The relaxed design.
    """

    selected: np.ndarray
    value: float
    bound: float
    method: str
    weights: np.ndarray | None = None
    info: np.ndarray = field(default=None, repr=False)
    criterion: str = ""

    @property
    def gap(self) -> float:
        """Rounding gap: value / bound - 1 for 'a' and 'target'; for 'd' value - bound (nats)."""
        if not np.isfinite(self.bound):
            return np.inf
        if self.criterion == "d":
            return float(self.value - self.bound)
        return float(self.value / self.bound - 1.0) if self.bound > 0 else np.inf


def _scaling(contributions, I0):
    """Diagonal D making D I D of unit diagonal on average: the relaxation's conditioning."""
    d = np.diag(I0) + np.einsum("nii->i", contributions) / len(contributions)
    return 1.0 / np.sqrt(np.maximum(d, 1e-300))


def _relax(contributions, I0, criterion: Criterion, N, start=150, rounds=6):
    """The relaxed design (n,) by cvxpy/Clarabel, solved on a working set of candidates.

    The relaxed optimum is sparse, and an interior-point iteration costs about the cube of the
    number of weights, so the problem is solved on the ``start`` candidates of most promise (the
    steepest at the uniform design) and the set is grown by those whose gradient at the solution
    says they would enter (column generation) until none would. The bound is computed over all
    candidates in any case, so it stays valid whatever the working set.
    """
    n = len(contributions)
    if n <= start:
        return _relax_on(contributions, I0, criterion, N)
    uniform = I0 + contributions.sum(0) * (N / n)
    working = np.argsort(criterion.gradient(uniform, contributions))[: max(start, 3 * N)]
    for _ in range(rounds):
        w = np.zeros(n)
        w[working] = _relax_on(contributions[working], I0, criterion, N)
        info = I0 + np.einsum("n,nij->ij", w, contributions)
        g = criterion.gradient(info, contributions)
        # At the optimum every weight below 1 has g_i >= the threshold of the weights in use.
        threshold = np.max(g[w > 1e-6 * w.max()]) if np.any(w < 1 - 1e-6) else -np.inf
        outside = np.setdiff1d(np.flatnonzero(g < threshold - 1e-9 * abs(threshold)), working)
        if outside.size == 0:
            return w
        working = np.union1d(working, outside[np.argsort(g[outside])][: max(N, 50)])
    return w


def _relax_on(contributions, I0, criterion: Criterion, N):
    """Solve the relaxed design over all of ``contributions`` (cvxpy, Clarabel)."""
    import cvxpy as cp

    n = len(contributions)
    D = _scaling(contributions, I0)
    S = contributions * np.outer(D, D)
    w = cp.Variable(n)
    p = len(D)
    info = I0 * np.outer(D, D) + cp.reshape(S.reshape(n, -1).T @ w, (p, p), order="C")
    info = (info + info.T) / 2
    if criterion.F is None:
        objective = cp.Minimize(-cp.log_det(info))
    else:
        FD = criterion.F * D  # tr(F I^-1 F^T) = tr(F D (D I D)^-1 D F^T)
        uniform = I0 + contributions.sum(0) * (N / n)
        FD = FD / np.sqrt(criterion.value(uniform))  # objective near 1 for the solver
        objective = cp.Minimize(cp.matrix_frac(FD.T, info))
    problem = cp.Problem(objective, [w >= 0, w <= 1, cp.sum(w) == N])
    with warnings.catch_warnings():  # "inaccurate" is judged by the certified bound instead
        warnings.simplefilter("ignore", UserWarning)
        problem.solve(solver=cp.CLARABEL)
    if w.value is None or problem.status not in ("optimal", "optimal_inaccurate"):
        raise RuntimeError(f"relaxation ended {problem.status}")
    return np.clip(np.asarray(w.value), 0.0, 1.0)


def _certified_bound(contributions, I0, criterion, w, N):
    """f(w) + min over the relaxed set of the linearisation at w: a lower bound (convexity)."""
    info = I0 + np.einsum("n,nij->ij", w, contributions)
    value = criterion.value(info)
    if not np.isfinite(value):
        return -np.inf
    g = criterion.gradient(info, contributions)
    return float(value + np.sort(g)[:N].sum() - g @ w)


def _greedy(contributions, I0, criterion, N, among=None, ridge=None):
    """Add, one at a time, the candidate that lowers the criterion most; returns the order."""
    among = np.arange(len(contributions)) if among is None else np.asarray(among)
    if ridge is None:  # a vanishing ridge lets the first picks be ranked before I is regular
        p = contributions.shape[-1]
        ridge = 1e-9 * np.trace(contributions.sum(0)) / p * np.eye(p)
    info = I0 + ridge
    chosen, free = [], list(among)
    for _ in range(N):
        vals = criterion.values(info + contributions[free])
        k = int(np.argmin(vals))
        chosen.append(free.pop(k))
        info = info + contributions[chosen[-1]]
    return np.array(chosen, dtype=int)


def _exchange(contributions, I0, criterion, selected, max_passes=30, shortlist=120):
    """Fedorov exchanges: swap a chosen for an unchosen candidate while the criterion drops."""
    chosen = np.zeros(len(contributions), bool)
    chosen[selected] = True
    info = I0 + contributions[chosen].sum(0)
    value = criterion.value(info)
    for _ in range(max_passes):
        improved = False
        for j in np.flatnonzero(chosen):
            # The swaps worth evaluating: the unchosen with the steepest gradient (to first
            # order the gain of adding one) — a shortlist that keeps a pass fast on big pools.
            free = np.flatnonzero(~chosen)
            if free.size == 0:  # every candidate chosen: nothing to exchange
                break
            if free.size > shortlist:
                g = criterion.gradient(info - contributions[j], contributions[free])
                free = free[np.argsort(g)[:shortlist]]
            vals = criterion.values(info - contributions[j] + contributions[free])
            k = int(np.argmin(vals))
            if vals[k] < value * (1 - 1e-9 * np.sign(value)) - 1e-300:
                chosen[j], chosen[free[k]] = False, True
                info = info - contributions[j] + contributions[free[k]]
                value = float(vals[k])
                improved = True
        if not improved:
            break
    return np.flatnonzero(chosen), info, value


def plan(contributions, N, criterion: Criterion, I0=None, relax=True, names=None) -> Design:
    """Choose N candidates minimising ``criterion``.

    Parameters
    ----------
    contributions : ndarray, shape (n, 18, 18)
        Per-candidate Fisher information (:func:`candidate_information`).
    N : int
        How many to choose, 1 <= N <= n.
    criterion : Criterion
    I0 : ndarray, shape (18, 18), optional
        Information of the data already measured (sequential design); default none.
    relax : bool
        Solve the convex relaxation first (else greedy only).
    names : (list of str, str), optional
        Another chain's coordinate names and unknowns, for :func:`check_determined`.

    Returns
    -------
    Design
    """
    contributions = np.asarray(contributions, dtype=float)
    n = len(contributions)
    if not 1 <= int(N) <= n:
        raise ValueError(f"Expected `n` between 1 and the {n} candidates, got {N}")
    N = int(N)
    p = contributions.shape[-1]  # 18 for X, Y, Z; 6 per unknown of another chain
    I0 = np.zeros((p, p)) if I0 is None else np.asarray(I0, dtype=float)
    check_determined(I0 + contributions.sum(0), *(("the candidates", *names) if names else ()))
    weights, bound, method = None, -np.inf, "greedy+exchange"
    if relax:
        try:
            weights = _relax(contributions, I0, criterion, N)
            bound = _certified_bound(contributions, I0, criterion, weights, N)
            method = "relaxation+exchange"
        except Exception as exc:  # solver failure or cvxpy missing: greedy still gives a design
            warnings.warn(f"design relaxation failed ({exc}); using greedy", stacklevel=2)
            weights = None
    if weights is not None:
        start = np.argsort(weights)[::-1][:N]
        if not np.isfinite(criterion.value(I0 + contributions[start].sum(0))):
            start = _greedy(contributions, I0, criterion, N)
    else:
        start = _greedy(contributions, I0, criterion, N)
    chosen, info, value = _exchange(contributions, I0, criterion, start)
    order = _greedy(contributions, I0, criterion, N, among=chosen)
    return Design(order, value, min(bound, value), method, weights, info, criterion.name)


def random_figures(
    contributions, N, criterion, I0=None, subsets=100, rng=0, progress=False
) -> dict:
    """The median over random N-subsets of each of :func:`design_figures`' figures."""
    from tqdm import tqdm

    rng = np.random.default_rng(rng)
    I0 = np.zeros(contributions.shape[1:]) if I0 is None else I0
    rows = []
    for _ in tqdm(range(subsets), desc="random subsets", disable=not progress, leave=False):
        pick = rng.choice(len(contributions), size=N, replace=False)
        rows.append(design_figures(I0 + contributions[pick].sum(0), criterion))
    return {key: float(np.median([r[key] for r in rows])) for key in rows[0]}


def information_of(data, prior, noise) -> np.ndarray:
    """Fisher information (18, 18) of measured data at the prior: a sequential design's I0."""
    return fisher_information(*data.measurements(), *prior, noise)


def learning_curve(contributions, sizes, criterion, I0=None, subsets=50, rng=0) -> list:
    """Planned and random (median) figures for each N of ``sizes``: what more data would buy.

    Returns
    -------
    list of dict
        ``{"n": N, "planned": design_figures(...), "random": random_figures(...),
        "bound": the relaxation's certified bound}`` per N.
    """
    out = []
    for N in sizes:
        d = plan(contributions, N, criterion, I0)
        out.append(
            {
                "n": int(N),
                "planned": design_figures(d.info, criterion),
                "random": random_figures(contributions, N, criterion, I0, subsets, rng),
                "bound": d.bound,
            }
        )
    return out
