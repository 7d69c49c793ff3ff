"""One estimate, one RMS figure: calibrate's refusal, its warning and its residual line agree."""

import re

from relax.data import CalibrationData
from relax.io import save
from studies.cli import main


def _rms(text, where):
    match = re.search(r"RMS(?: residuals)? ([\d.]+) deg, ([\d.]+) mm", text)
    assert match, f"no RMS figures in {where}: {text!r}"
    return float(match.group(1)), float(match.group(2))


def test_inconsistent_data_show_one_rms_figure(nao, tmp_path, capsys):
    """B paired one row late (NAO, every 2nd row): residuals of ~6 deg and ~20 mm, where the
    tangent-space norm and the translation distance differ in the third digit (22.08 against
    22.03 mm), so two definitions would show as two figures."""
    d = CalibrationData(nao.A[2::2], nao.B[:-2:2], nao.C[2::2], name="late")
    path = save(d, tmp_path / "late.csv")
    assert main(["calibrate", str(path)]) == 3  # inconsistent (relax.quality.EXIT_CODES)
    refused = _rms(capsys.readouterr().err, "the refusal")
    assert main(["calibrate", str(path), "--accept-inconsistent"]) == 0
    out = capsys.readouterr()
    warned = _rms(out.err, "the warning")
    printed = _rms(re.search(r"B residuals: .*", out.out).group(0), "the B residuals line")
    assert refused == warned == printed
