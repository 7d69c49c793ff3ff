"""``--chain "A X B = Y"`` for every command: the option, the refusal, and ``calibrate``'s output.

The default chain, ``"A X B = Y C Z"``, keeps each command's own path and output. Another chain
reads the file's streams (:func:`relax.io.load_streams`: CSV columns ``S_tx ... S_qz`` or
``S_r{0..2}c{0..3}`` for any stream S, ``.npz`` arrays by name), and either the command serves it
(``calibrate``, ``calibrate --robust``) or refuses it in one line saying what is not yet
available for that chain (exit 2).
"""

from __future__ import annotations

import warnings

import numpy as np

from ._common import BUILTIN, figures_line, init_line, print_json, refuse_or_mark

#: As :data:`relax.chain.DEFAULT_CHAIN` (not imported: the parser is built before any numerics).
DEFAULT = "A X B = Y C Z"
#: The letters a chain's unknowns may have on the command line (:data:`relax.chain.model
#: .UNKNOWN_LETTERS`): any other factor must be a stream of the file.
_UNKNOWNS = "W, X, Y, Z"


def add_chain_argument(parser, served=True):
    """``--chain EQUATION`` (default ``"A X B = Y C Z"``); ``served=False``: the command refuses
    any other chain (the help says so)."""
    tail = (
        "; the file then names the streams (CSV columns S_tx..S_qz, npz arrays)"
        if served
        else "; this command serves only the default chain so far and refuses another"
    )
    parser.add_argument(
        "--chain",
        default=None,
        metavar="EQUATION",
        help=f"the closed chain, e.g. 'A X B = Y', 'A X = Y B', 'A X B Y = Z C W D' (default "
        f"'{DEFAULT}'): factors that are streams of the file are measured, {_UNKNOWNS} "
        f"unknown{tail}",
    )


def other_chain(args):
    """The parsed ``--chain`` where it is not the default, else None (a bad equation: a
    ValueError, exit 2)."""
    text = getattr(args, "chain", None)
    if text is None:
        return None
    from relax.chain import Chain

    chain = Chain.parse(text)
    return None if chain.is_default else chain


def refuse_chain(args, command, missing, hint="`axbycz calibrate --chain` calibrates it"):
    """Raise the one-line refusal (exit 2) where ``--chain`` names another chain: ``missing``
    says what is not yet available for it, ``hint`` what to do instead."""
    chain = other_chain(args)
    if chain is not None:
        raise ValueError(
            f"`{command} --chain '{chain.equation}'`: {missing} is not yet available for this "
            f"chain (only for '{DEFAULT}'); {hint}"
        )


def load_chain(file, equation):
    """``(chain, data)``: the chain with the file's streams known, and those streams.

    Raises
    ------
    ValueError
        A factor that is neither a stream of the file nor one of the unknown letters W-Z (a
        missing stream, named with the streams the file has).
    """
    from relax.chain import Chain, ChainData
    from relax.io import load_streams, stream_names

    if file in BUILTIN:
        data = ChainData.from_calibration(BUILTIN[file]())
        names = tuple(data.streams)
    else:
        data, names = None, stream_names(file)
    chain = Chain.parse(equation, streams=names)
    missing = [u for u in chain.unknowns if u not in _UNKNOWNS]
    if missing:
        raise ValueError(
            f"Expected stream{'s' if len(missing) > 1 else ''} {', '.join(missing)} of "
            f"{chain.equation!r} in {file!r}, which has {', '.join(names) or 'none'} "
            f"(unknowns are {_UNKNOWNS})"
        )
    return chain, (data if data is not None else load_streams(file, chain.streams))


def add_stream_noise_argument(parser):
    """``--noise S=ROT_DEG,TRANS_MM`` (repeatable): any stream's noise for another chain."""
    parser.add_argument(
        "--noise",
        action="append",
        default=None,
        metavar="S=ROT_DEG,TRANS_MM",
        help="with --chain: the noise of stream S (per-axis standard deviations), for any "
        "stream (D of 'A X B Y = Z C W D'); repeatable; --noise-A/B/C say the same of A, B, C",
    )


def refuse_stream_noise(args):
    """``--noise S=...`` belongs to another chain: refuse it on the default chain's path."""
    if getattr(args, "noise", None):
        raise ValueError(
            f"Expected `--noise S=ROT_DEG,TRANS_MM` only with another `--chain`, got "
            f"{args.noise[0]!r} for '{DEFAULT}': use --noise-A, --noise-B, --noise-C"
        )


def chain_noise(args, chain):
    """``--noise-S`` and ``--noise S=...`` (ROT_DEG,TRANS_MM) per stream of the chain, in rad
    and m; None if none."""
    from ._common import rotation_translation

    out = {}
    for item in getattr(args, "noise", None) or ():
        name, sep, text = item.partition("=")
        if not sep or name.strip() not in chain.streams:
            raise ValueError(
                f"Expected `--noise` as S=ROT_DEG,TRANS_MM with S a stream of {chain.equation!r} "
                f"({', '.join(chain.streams)}), got {item!r}"
            )
        out[name.strip()] = rotation_translation(text, f"--noise {name.strip()}")
    for src in "ABC":
        text = getattr(args, f"noise_{src}", None)
        if text is None:
            continue
        if src not in chain.streams:
            raise ValueError(
                f"Expected `--noise-{src}` to name a stream of {chain.equation!r} "
                f"({', '.join(chain.streams)})"
            )
        out[src] = rotation_translation(text, f"--noise-{src}")
    return out or None


def _unknown_lines(name, T, se):
    from relax.quaternion import quaternion_from_matrix
    from relax.so3 import log_so3

    w = log_so3(T[:3, :3])
    angle = float(np.linalg.norm(w))
    axis = w / angle if angle > 0 else np.array([0.0, 0.0, 1.0])
    q = quaternion_from_matrix(T[:3, :3])
    t = 1e3 * T[:3, 3]
    lines = [
        f"{name}: rotation {np.degrees(angle):.6f} deg about ({axis[0]:.6f}, {axis[1]:.6f}, "
        f"{axis[2]:.6f}); quaternion (w, x, y, z) = ({q[0]:.8f}, {q[1]:.8f}, {q[2]:.8f}, "
        f"{q[3]:.8f})",
        f"   translation ({t[0]:.4f}, {t[1]:.4f}, {t[2]:.4f}) mm",
    ]
    if se:
        lines.append(
            f"   standard errors: rotation {se['rotation_deg']:.4f} deg, translation "
            f"{se['translation_mm']:.4f} mm (per axis, RMS of the three; the Cramér-Rao bound "
            f"at the estimate)"
        )
    return lines


def _noise_line(est):
    noise = est.diagnostics.get("noise") or {}
    S = noise.get("measured")
    if S is None:
        return None
    rot, tr = noise["scales"][S]
    how = "estimated" if S in noise.get("estimated", []) else "given"
    return f"noise of {S} ({how}, per-axis sd): {np.degrees(rot):.4f} deg, {1e3 * tr:.4f} mm"


#: calibrate's options that a chain other than the default does not take yet, and why.
_NOT_FOR_CHAINS = {
    "hand_eye": "--hand-eye (the Z0 step of 'dq', an A X B = Y C Z initializer)",
    "crb": "--crb (the standard errors printed are the Cramér-Rao bound at the estimate)",
    "certify": "--certify se3 (the SE(3) certificate)",
    "export": "--export (frames named for X, Y, Z)",
}


def calibrate_chain_command(args, chain):
    """``axbycz calibrate FILE --chain EQUATION``: exit status as every command's."""
    from relax.calibrate import calibrate
    from relax.chain.quality import chain_findings
    from relax.errors import InconsistentDataWarning
    from relax.quality import judge

    for key, what in _NOT_FOR_CHAINS.items():
        if getattr(args, key, None):
            raise ValueError(
                f"`calibrate --chain '{chain.equation}'`: {what} is not yet available for this "
                f"chain (only for '{DEFAULT}')"
            )
    if getattr(args, "objective", "ml") != "ml":
        raise ValueError(
            f"Expected `--objective ml` with `--chain '{chain.equation}'` (its refiner is the ML "
            f"one), got {args.objective!r}"
        )
    chain, data = load_chain(args.file, chain.equation)
    noise = chain_noise(args, chain)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InconsistentDataWarning)  # the verdict reports it
        est = calibrate(
            data,
            chain=chain,
            init=args.init,
            refine=not args.no_refine,
            noise=noise,
            robust=args.robust,
        )
    verdict = judge(chain_findings(data, est), est)
    if not refuse_or_mark(verdict, args.accept_inconsistent, est):
        return verdict.exit_code
    cons = est.diagnostics["consistency"]
    if args.json:
        out = est.to_dict()
        out.update(verdict.to_dict())
        out["streams"] = list(chain.streams)
        out["measured"] = chain.measured
        out["residuals"] = {
            k: cons[k]
            for k in (
                "median_rotation_deg",
                "median_translation_mm",
                "rms_rotation_deg",
                "rms_translation_mm",
                "rows",
            )
        }
        print_json(out)
        return 0
    print(
        f"{args.file}: {data.n} measurements of {', '.join(chain.streams)}; chain "
        f"{chain.equation} (unknowns {', '.join(chain.unknowns)}; residuals at {chain.measured})"
    )
    print(f"method={est.method}")
    print(init_line(est.diagnostics["init_choice"]))
    print(verdict.line())
    se = est.standard_errors()
    for name, T in est.unknowns.items():
        print("\n".join(_unknown_lines(name, T, se.get(name))))
    robust = est.diagnostics.get("robust")
    if robust is not None:
        print(
            f"robust {args.robust}: {robust['n_inliers']} of {data.n} measurements inliers "
            f"(flags in --json diagnostics.inliers)"
        )
    print(f"{chain.measured} residuals: {figures_line(cons)} (n = {data.n})")
    line = _noise_line(est)
    if line:
        print(line)
    total = est.wall_time + (est.initial.wall_time if est.initial is not None else 0.0)
    print(f"time {1e3 * total:.2f} ms")
    return 0
