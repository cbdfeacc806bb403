"""Every test the docs cite (``tests/<file>.py::<test>`` or ``::<test>`` after one) exists."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]
CITE = re.compile(r"`(tests/[\w/]+\.py)(?:::(\w+))?`|`::(\w+)")


def _test_names(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)}


def test_cited_tests_exist():
    missing = []
    for doc in DOCS:
        for line_no, line in enumerate(doc.read_text().splitlines(), start=1):
            current: Path | None = None
            for m in CITE.finditer(line):
                file, name, cont = m.group(1), m.group(2), m.group(3)
                if file:
                    current = ROOT / file
                    if not current.is_file():
                        missing.append(f"{doc.name}:{line_no}: {file} does not exist")
                        current = None
                        continue
                    name = name or None
                else:
                    name = cont
                if name and current is not None and name not in _test_names(current):
                    missing.append(f"{doc.name}:{line_no}: {current.relative_to(ROOT)}::{name} does not exist")
    assert not missing, "\n".join(missing)
