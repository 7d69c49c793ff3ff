"""``axbycz check FILE --chain EQUATION``: another chain's data-quality report
(:func:`relax.chain.check.check_chain`): counts, the fit ``calibrate --chain`` makes with the same
options and its residuals, the outliers, the streams' directions, the units, the verdict."""

from __future__ import annotations

from ._chain import chain_noise, load_chain
from ._common import figures_line, init_line, print_json


def check_chain_command(args, chain):
    """Exit status of the verdict, as ``check``'s."""
    from relax.chain.check import check_chain

    chain, data = load_chain(args.file, chain.equation)
    rep = check_chain(data, chain, args.init, chain_noise(args, chain), args.robust)
    est, verdict = rep["estimate"], rep["verdict"]
    out = {
        "file": str(args.file),
        "chain": chain.equation,
        "streams": list(chain.streams),
        "measured": chain.measured,
        "n": data.n,
        **verdict.to_dict(),
        "findings": [
            {"level": f.level, "what": f.what, "message": f.message} for f in rep["findings"]
        ],
        "outliers": rep["outliers"],
        "conventions": rep["conventions"],
        "repair": {
            "verdict": "not ranked",
            "message": "the repair search is not yet available for this chain",
        },
    }
    if est is not None:
        out["calibration"] = {
            "method": est.method,
            "init_choice": est.diagnostics["init_choice"],
            "consistency": est.diagnostics["consistency"],
            "noise": est.diagnostics.get("noise"),
            "standard_errors": est.standard_errors(),
        }
    if args.json:
        print_json(out)
        return verdict.exit_code
    print(
        f"{args.file}: {data.n} measurements of {', '.join(chain.streams)}; chain "
        f"{chain.equation} (unknowns {', '.join(chain.unknowns)}; residuals at {chain.measured})"
    )
    if est is not None:
        print(f"  {init_line(est.diagnostics['init_choice'])}; method {est.method}")
        cons = est.diagnostics["consistency"]
        print(f"  {chain.measured} residuals: {figures_line(cons)}")
        if "limit_rotation_deg" in cons:
            print(
                f"  plausible limits (no --noise-{chain.measured} given): median residual norms "
                f"below {cons['limit_rotation_deg']:.3g} deg and "
                f"{cons['limit_translation_mm']:.3g} mm"
            )
        else:
            print(
                f"  against the given noise: median whitened residual "
                f"{cons['median_whitened']:.3g} (limit {cons['limit_whitened']:.3g})"
            )
    for row in rep["conventions"]:
        if "error" in row:
            print(f"  convention {row['convention']:22s} does not solve: {row['error']}")
        else:
            print(
                f"  convention {row['convention']:22s} median residuals "
                f"{row['median_rotation_deg']:.4g} deg, {row['median_translation_mm']:.4g} mm"
                + (" (refined)" if row.get("refined") else " (closed form)")
            )
    for f in rep["findings"]:
        print(f"  {f.level}: {f.message}")
    print("  repair search: not yet available for this chain")
    print(verdict.line())
    return verdict.exit_code
