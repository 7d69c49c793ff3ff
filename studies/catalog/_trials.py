"""Trial functions and method lists shared by the catalog's studies (see :mod:`studies.runner`).

A method is named ``"INIT"`` (the initializer alone) or ``"INIT+OBJECTIVE"``
(the initializer, then the shared refiner with that objective), for example
``"dq"``, ``"dq+ml"``, ``"dq+two-stage"``. The pseudo-method ``"crb"`` returns
the Cramér–Rao bound of the trial's joint measurements instead of an estimate
(``"crb-all"``: of the joint and the hand-eye measurements together), and
``"truth@S"`` starts the refiner from the truth perturbed by ``S`` degrees and
``S`` centimetres (basin of attraction).
"""

from __future__ import annotations

import inspect

import numpy as np

from relax.calibrate import calibrate
from relax.chain import DEFAULT_CHAIN, Chain
from relax.estimate import Estimate
from relax.metrics import euler_zyx, pose_errors
from relax.refiner import OBJECTIVES, refine
from relax.registry import get_initializer, initializers
from relax.residuals import predict_B
from relax.se3 import exp_se3, inverse_transform
from relax.so3 import rotation_angle
from relax.units import deg_to_rad, m_to_mm, rad_to_deg

from ..runner import Study
from ..scenarios import draw

__all__ = [
    "methods",
    "seeded_options",
    "applicable",
    "parse_method",
    "method_trial",
    "per_sample_trial",
    "b_error_samples",
    "SUCCESS",
]


#: A refinement counts as a success when every rotation error is below 1 degree and every
#: translation error below 10 mm (the errors at the studies' noise are about 100 times smaller).
SUCCESS = {"rotation_deg": 1.0, "translation_mm": 10.0}


def dual_robot_initializers(available=None) -> list:
    """The initializers of ``"A X B = Y C Z"``, the chain of these studies, by name.

    ``available`` (name -> Initializer) defaults to the registered ones.

    The registry also holds initializers of other chains (``linear``: any chain but this one,
    called with a ``chain``); a study of this chain that listed them would gain rows of
    failures (its tables would change with every initializer of another chain).
    """
    chain = Chain.parse(DEFAULT_CHAIN)
    available = initializers() if available is None else available
    return sorted(n for n, spec in available.items() if spec.requirements.serves(chain))


def methods(objectives=OBJECTIVES, raw=True, exclude=()) -> tuple:
    """Every initializer of the chain alone (``raw``) and followed by each refiner objective."""
    out = []
    for name in dual_robot_initializers():
        if name in exclude:
            continue
        if raw:
            out.append(name)
        out += [f"{name}+{obj}" for obj in objectives]
    return tuple(out)


def seeded_options(init, rng) -> dict:
    """``{"rng": rng}`` for an initializer that takes ``rng`` (random restarts), else ``{}``.

    A study passes its trial's generator so that a random initializer (``pem``) is
    reproducible from the study's seed like everything else in the trial.
    """
    params = inspect.signature(get_initializer(init).function).parameters
    return {"rng": rng} if "rng" in params else {}


def applicable(methods, scenario, size=30, noise=1.0, seed=0):
    """The methods whose initializer can run on a scenario's data, and why the others cannot.

    One draw of the scenario is tried with each initializer (no refinement); a
    ``ValueError`` saying the initializer *needs* data that the scenario does
    not record (a hand-eye, C-fixed or B-fixed group) removes its methods.
    Any other failure is kept: it is a result for the study to record.
    """
    d = draw(scenario, size, noise, seed)
    verdict = {}
    for init in dict.fromkeys(
        m.partition("+")[0] for m in methods if not m.startswith(("truth@", "crb"))
    ):
        try:
            calibrate(d.data, init=init, refine=False)
        except ValueError as exc:
            if "needs" in str(exc):
                verdict[init] = str(exc).splitlines()[0]
        except Exception:  # noqa: BLE001 - recorded by the trials themselves
            pass
    keep = tuple(m for m in methods if m.partition("+")[0] not in verdict)
    return keep, verdict


def parse_method(method):
    """``"dq+ml"`` -> ``("dq", "ml")``; ``"dq"`` -> ``("dq", None)``."""
    init, _, obj = method.partition("+")
    if obj and obj not in OBJECTIVES:
        raise ValueError(
            f"Expected a refiner objective in {OBJECTIVES} after '+' in {method!r}, got {obj!r}"
        )
    return init, (obj or None)


def b_error_samples(test, X, Y, Z, B_true=None):
    r"""Per-measurement errors of :math:`B_{cal} = (A X)^{-1} Y C Z` (paper, eqs. 26–27).

    Against the noise-free ``B_true`` when given (simulations), else against
    the measured B of ``test`` (held-out real data).

    Returns
    -------
    dict of ndarray, shape (k,) each
        ``alpha_deg, beta_deg, gamma_deg`` (ZYX Euler differences),
        ``x_mm, y_mm, z_mm``, ``rotation_deg`` (geodesic angle) and
        ``translation_mm`` (distance).
    """
    P = predict_B(test.A, test.C, X, Y, Z)
    B = test.B if B_true is None else B_true
    d_euler = euler_zyx(P[:, :3, :3]) - euler_zyx(B[:, :3, :3])
    d_euler = (d_euler + np.pi) % (2 * np.pi) - np.pi
    dt = P[:, :3, 3] - B[:, :3, 3]
    E = inverse_transform(B) @ P
    out = {f"{a}_deg": rad_to_deg(d_euler[:, k]) for k, a in enumerate(("alpha", "beta", "gamma"))}
    out.update({f"{a}_mm": m_to_mm(dt[:, k]) for k, a in enumerate("xyz")})
    out["rotation_deg"] = rad_to_deg(rotation_angle(E[:, :3, :3]))
    out["translation_mm"] = m_to_mm(np.linalg.norm(dt, axis=1))
    return out


def _perturbed_truth(truth, size_deg, rng):
    """Each of X, Y, Z moved by ``size_deg`` degrees about a random axis and ``size_deg`` cm.

    The translation is in a random direction.
    """
    xi = np.zeros((3, 6))
    for k in range(3):
        w = rng.standard_normal(3)
        v = rng.standard_normal(3)
        xi[k, :3] = deg_to_rad(size_deg) * w / np.linalg.norm(w)
        xi[k, 3:] = 0.01 * size_deg * v / np.linalg.norm(v)
    return tuple(T @ exp_se3(x) for T, x in zip(truth, xi))


def _estimate(method, d, rng):
    if method.startswith("truth@"):
        if d.truth is None:
            raise ValueError(f"Method {method!r} needs a scenario with a known truth")
        size = float(method[6:].partition("+")[0])
        obj = method.partition("+")[2] or "ml"
        start = Estimate(*_perturbed_truth(d.truth, size, rng), method=method.partition("+")[0])
        return refine(d.data, start, objective=obj)
    init, obj = parse_method(method)
    return calibrate(
        d.data,
        init=init,
        refine=obj is not None,
        objective=obj or "ml",
        init_options=seeded_options(init, rng) or None,
    )


def _crb_row(d, hand_eye=False):
    """The bound for the joint measurements only (what ``two-stage`` and ``frobenius`` use), or with
    the hand-eye group (what the ``"ml"`` refiner uses, ``CalibrationData.measurements``)."""
    from uncertainty.laplace import cramer_rao_bound, summarize_covariance

    if d.truth is None or d.noise is None:
        raise ValueError(
            "The Cramér–Rao bound needs a scenario with a known truth and a Gaussian noise model"
        )
    A, C = d.data.A, d.data.C
    if hand_eye and d.data.has_hand_eye:  # the same equation holds for the held-still rows
        A, C = np.concatenate([A, d.data.A_he]), np.concatenate([C, d.data.C_he])
    s = summarize_covariance(cramer_rao_bound(A, C, d.truth, d.noise))
    row = {"ok": True, "error": ""}
    for k in "XYZ":
        row[f"{k}_rot_deg"] = rad_to_deg(np.sqrt(s[k]["rotation_sq"]))
        row[f"{k}_trans_mm"] = m_to_mm(np.sqrt(s[k]["translation_sq"]))
    return row


def _summary(est, d):
    e = b_error_samples(d.test, *est.transforms, B_true=d.B_true)
    row = {}
    for key, v in e.items():
        if key in ("rotation_deg", "translation_mm"):
            row[f"median_{key}"] = float(np.median(v))
            row[f"rms_{key}"] = float(np.sqrt(np.mean(v**2)))
        else:
            row[f"rms_{key}"] = float(np.sqrt(np.mean(v**2)))
    if d.truth is not None:
        errs = pose_errors(est, d.truth)
        for k, (r, t) in errs.items():
            row[f"{k}_rot_deg"] = rad_to_deg(r)
            row[f"{k}_trans_mm"] = m_to_mm(t)
        worst_deg = rad_to_deg(max(errs[k][0] for k in "XYZ"))
        worst_mm = m_to_mm(max(errs[k][1] for k in "XYZ"))
        row["success"] = bool(
            worst_deg < SUCCESS["rotation_deg"] and worst_mm < SUCCESS["translation_mm"]
        )
    return row


def _times(est):
    init_t = est.initial.wall_time if est.initial is not None else est.wall_time
    ref_t = est.wall_time if est.initial is not None else 0.0
    return {
        "init_time_s": float(init_t),
        "refine_time_s": float(ref_t),
        "time_s": float(init_t + ref_t),
    }


def method_trial(config, rng):
    """One method on one draw of a scenario: B errors on the evaluation set, pose errors, times.

    A method that raises (a degenerate data set, a missing hand-eye group, a
    solver failure) gives a row with ``ok = False`` and the message: failures
    are results of a comparison.
    """
    d = draw(config["scenario"], config["size"], config["noise"], rng)
    method = config["method"]
    if method in ("crb", "crb-all"):
        return [_crb_row(d, hand_eye=method == "crb-all")]
    try:
        est = _estimate(method, d, rng)
    except Exception as exc:  # noqa: BLE001 - a method's failure is a result of the study
        return [
            {
                "ok": False,
                "error": f"{type(exc).__name__}: {exc}".splitlines()[0][:300],
                **({"success": False} if d.truth is not None else {}),
            }
        ]
    if not all(np.all(np.isfinite(T)) for T in est.transforms):
        return [
            {
                "ok": False,
                "error": "non-finite estimate",
                **({"success": False} if d.truth is not None else {}),
            }
        ]
    return [{"ok": True, "error": "", **_summary(est, d), **_times(est)}]


def per_sample_trial(config, rng):
    """As :func:`method_trial`, one row per evaluated measurement (``sample``).

    Each row has the measurement's six error components.
    """
    d = draw(config["scenario"], config["size"], config["noise"], rng)
    try:
        est = _estimate(config["method"], d, rng)
    except Exception as exc:  # noqa: BLE001
        return [{"ok": False, "error": f"{type(exc).__name__}: {exc}".splitlines()[0][:300]}]
    e = b_error_samples(d.test, *est.transforms, B_true=d.B_true)
    k = len(e["rotation_deg"])
    train = np.zeros(k, bool)
    if (
        d.pooled
    ):  # the evaluation set is the pool whose first `size` measurements were the training set
        train[: d.data.n] = True
    return [
        {
            "ok": True,
            "error": "",
            "sample": i,
            "training": bool(train[i]),
            **{key: float(v[i]) for key, v in e.items()},
        }
        for i in range(k)
    ]


def paper31_study(name, trial, config, seed=0):
    """A study of ``trial`` on the paper's section 3.1 simulation, and the methods left out.

    ``config`` gives ``objectives``, ``sizes`` and ``trials``; every applicable initializer
    is run alone and with each objective, at the paper's noise level.
    """
    ms, skipped = applicable(methods(config["objectives"]), "paper31")
    study = Study(
        name,
        trial,
        scenarios=("paper31",),
        methods=ms,
        sizes=config["sizes"],
        noise_levels=(1.0,),
        trials=config["trials"],
        seed=seed,
    )
    return study, skipped
