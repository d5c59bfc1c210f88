"""docs/design.md stays true: every test it cites (file and function) exists."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DESIGN = (ROOT / "docs" / "design.md").read_text()


def test_every_cited_test_exists():
    cited = set(re.findall(r"(tests/test_\w+\.py)::(test_\w+)", DESIGN))
    assert len(cited) >= 10  # the errata and constants cite their tests
    for path, name in sorted(cited):
        tree = ast.parse((ROOT / path).read_text())
        names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert name in names, f"{path}::{name}"


def test_every_cited_test_file_exists():
    for path in sorted(set(re.findall(r"tests/test_\w+\.py", DESIGN))):
        assert (ROOT / path).is_file(), path
