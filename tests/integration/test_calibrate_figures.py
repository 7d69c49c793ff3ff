"""One estimate, one RMS figure: calibrate's inconsistent-data line and its residual summary."""

import re

import numpy as np

from relax.data import CalibrationData
from relax.io import save
from relax.metrics import b_errors, summarize_b_errors
from studies.cli import main


def _rms(text, where):
    match = re.search(r"RMS(?: residuals)? ([\d.]+) deg, ([\d.]+) mm", text)
    assert match, f"no RMS figures in {where}: {text!r}"
    return float(match.group(1)), float(match.group(2))


def test_inconsistent_data_show_one_rms_figure(nao, tmp_path, capsys):
    """B paired one row late (NAO, every 2nd row): residuals of ~6 deg and ~20 mm, where the
    tangent-space norm and the translation distance differ in the third digit."""
    d = CalibrationData(nao.A[2::2], nao.B[:-2:2], nao.C[2::2], name="late")
    path = save(d, tmp_path / "late.csv")
    assert main(["calibrate", str(path)]) == 1
    refused = _rms(capsys.readouterr().err, "the refusal")
    assert main(["calibrate", str(path), "--accept-inconsistent"]) == 0
    out = capsys.readouterr()
    warned = _rms(out.err, "the warning")
    summary_line = re.search(r"B residuals: .*", out.out).group(0)
    printed = _rms(summary_line, "the B residuals line")
    # the same numbers, to the warning's four significant digits
    for a, b in zip(warned, printed):
        assert float(f"{b:.4g}") == a, (warned, printed)
    assert refused == warned
    # and they are b_errors' RMS (the metric of every table), at the printed estimate
    assert main(["calibrate", str(path), "--accept-inconsistent", "--json"]) == 0
    est = {
        k: np.array(v)
        for k, v in __import__("json").loads(capsys.readouterr().out).items()
        if k in "XYZ"
    }
    s = summarize_b_errors(b_errors(d.A, d.B, d.C, est["X"], est["Y"], est["Z"]))
    np.testing.assert_allclose(printed, (s["rms_rotation_deg"], s["rms_translation_mm"]), atol=1e-4)
