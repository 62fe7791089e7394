"""docs/reliability.md and the tests match one to one: every test a table names exists,
and every test in tests/reliability/ is named in a table."""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "reliability.md"
REFERENCE = re.compile(r"`(tests/[\w/]+\.py)::(test_\w+)`")


def _tests_in(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    return {node.name for node in tree.body if isinstance(node, ast.FunctionDef) and node.name.startswith("test_")}


def _table_references() -> list[tuple[str, str]]:
    refs = []
    for line in DOC.read_text().splitlines():
        if line.startswith("|") and not line.startswith("|---"):
            refs += REFERENCE.findall(line.split("|")[-2] if line.rstrip().endswith("|") else line)
    return refs


def test_every_referenced_test_exists():
    refs = _table_references()
    assert len(refs) >= 40
    missing = [f"{path}::{name}" for path, name in refs
               if not (REPO / path).is_file() or name not in _tests_in(REPO / path)]
    assert not missing, f"docs/reliability.md names tests that do not exist: {missing}"


def test_every_reliability_test_is_in_a_table():
    named = {(path, name) for path, name in _table_references()}
    here = Path(__file__).resolve().parent
    unlisted = [f"{p.relative_to(REPO)}::{name}" for p in sorted(here.glob("test_*.py")) if p != Path(__file__).resolve()
                for name in sorted(_tests_in(p)) if (str(p.relative_to(REPO)), name) not in named]
    assert not unlisted, f"tests missing from docs/reliability.md: {unlisted}"
