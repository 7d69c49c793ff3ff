"""studies/ keeps its kinds apart: peer checks in studies/peers/, benchmarks in studies/bench/,
and every relative import (lazy ones inside functions too) names a module that exists."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
STUDIES = ROOT / "studies"


def test_no_peer_check_or_benchmark_at_the_top_level():
    top = sorted(p.stem for p in STUDIES.glob("*.py"))
    stray = [n for n in top if re.match(r"(bench|peer|sui_paper$|refine_timing$)", n)]
    assert not stray, f"move {stray} into studies/bench/ or studies/peers/"
    assert {"methods", "certify", "plan", "posterior", "refine"} <= {
        p.stem for p in (STUDIES / "bench").glob("*.py")
    }
    assert {"pem", "prob3", "sui_paper", "page"} <= {
        p.stem for p in (STUDIES / "peers").glob("*.py")
    }


def _exists(dotted):
    path = ROOT.joinpath(*dotted.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def test_relative_imports_resolve():
    broken = []
    for path in sorted(STUDIES.rglob("*.py")):
        package = list(path.relative_to(ROOT).parts[:-1])  # relative imports start here
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.ImportFrom) and node.level):
                continue
            base = ".".join(package[: len(package) - (node.level - 1)])
            if node.module:
                ok, name = _exists(f"{base}.{node.module}"), f"{base}.{node.module}"
            else:  # `from . import x`: x a module of the package, or an attribute of it
                ok, name = _exists(base), base
            if not ok:
                broken.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {name}")
    assert not broken, broken
