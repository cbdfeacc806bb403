"""Every command the README and docs/ show is executed somewhere: by a test, or by .ci/run.

Commands are matched by their head: the make target (`make train`) or the akhcfs subcommand
(`akhcfs evaluate`). The only exception is `make data`, which needs the dev sources in ../shared (its Python entry
point, build_default_catalogue, is run by tests/data/test_catalogue.py where ../shared exists).
"""

from __future__ import annotations

import re

from akhcfs_sumo.paths import REPO_ROOT

NEEDS_SHARED = {"make data"}


def documented_heads() -> set[str]:
    heads = set()
    for md in [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "docs").glob("*.md"))]:
        text = md.read_text()
        snippets = re.findall(r"```bash\n(.*?)```", text, re.S) + re.findall(r"`([^`\n]+)`", text)
        for snip in snippets:
            for line in snip.splitlines():
                for m in re.finditer(r"(?:^|\s|/)(make|akhcfs)\s+([a-z][a-z-]*)", line):
                    heads.add(f"{m.group(1)} {m.group(2)}")
    return heads


def covered_heads() -> set[str]:
    ci = (REPO_ROOT / ".ci" / "run").read_text()
    heads = {f"make {t}" for t in re.findall(r"^\s*(?:xvfb-run [^\n]*?)?make ([a-z-]+)", ci, re.M)}
    tests = "\n".join(p.read_text() for p in (REPO_ROOT / "tests").rglob("*.py"))
    for sub in re.findall(r'(?:main\(\[|AKHCFS, |\[\*AKHCFS, |"akhcfs_sumo\.cli", )"([a-z-]+)"', tests):
        heads.add(f"akhcfs {sub}")
    walk = (REPO_ROOT / "docs" / "walkthrough.md").read_text()  # run command by command by test_walkthrough.py
    for cmd in re.findall(r"```bash\n(.*?)```", walk, re.S):
        for m in re.finditer(r"(make|akhcfs)\s+([a-z][a-z-]*)", cmd):
            heads.add(f"{m.group(1)} {m.group(2)}")
    return heads


def test_every_documented_command_is_run_by_a_test_or_ci():
    doc = documented_heads()
    missing = sorted(doc - covered_heads() - NEEDS_SHARED)
    assert not missing, f"documented but never executed: {missing}"
    assert {"make experiment", "make test", "akhcfs evaluate", "akhcfs gui"} <= doc
