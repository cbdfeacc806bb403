"""Records of key version 1 (policy named by path): adopted where their inputs provably were the files read now.

A record under a task's :attr:`~akhcfs_sumo.sweep.tasks.Task.legacy_key` is adopted (rewritten under the content
key) when its controller reads no file, or when its code version is a clean commit at which every file the
controller reads has the bytes it has now; any other such record is left alone and its run runs again. The rule:
docs/sweep.md, section "Records of key version 1 (`akhcfs_sumo.sweep.legacy`)".
"""

from __future__ import annotations

import hashlib
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from akhcfs_sumo.paths import IN_CHECKOUT, REPO_ROOT
from akhcfs_sumo.sweep.keys import Input


def blob_id(data: bytes) -> str:
    """Git's object id of a file with these bytes (``git hash-object``)."""
    return hashlib.sha1(b"blob %d\0" % len(data) + data, usedforsecurity=False).hexdigest()


class LegacyCheck:
    """Whether a record of the old key form ran the inputs of now (git lookups cached per commit and file)."""

    def __init__(self, root: Path = REPO_ROOT, use_git: bool = IN_CHECKOUT) -> None:
        """Look up committed files in the repository at ``root`` (none when ``use_git`` is False)."""
        self.root = root.resolve()
        self.use_git = use_git
        self._blobs: dict[tuple[str, str], str | None] = {}
        self._now: dict[Path, str] = {}

    def _committed(self, version: str, rel: str) -> str | None:
        """The blob id of ``rel`` at commit ``version`` (None: no such commit or file)."""
        k = (version, rel)
        if k not in self._blobs:
            try:
                p = subprocess.run(["git", "--no-optional-locks", "-C", str(self.root), "rev-parse", "--verify",
                                    "-q", f"{version}:{rel}"], capture_output=True, text=True, timeout=10,
                                   check=False)
                self._blobs[k] = (p.stdout.strip() or None) if p.returncode == 0 else None
            except (OSError, subprocess.SubprocessError):
                self._blobs[k] = None
        return self._blobs[k]

    def _current(self, path: Path) -> str:
        """The blob id of the file as it is now."""
        if path not in self._now:
            self._now[path] = blob_id(path.read_bytes())
        return self._now[path]

    def verified(self, rec: dict[str, Any], inputs: Sequence[Input]) -> bool:
        """Whether ``rec`` (an old-form record) ran exactly the files ``inputs`` holds now (module docstring)."""
        if not inputs:
            return True
        version = str((rec.get("info") or {}).get("code_version") or "")
        if not self.use_git or not version or version.endswith("-dirty") or version == "unknown":
            return False
        for i in inputs:
            try:
                rel = i.path.resolve().relative_to(self.root).as_posix()
                now = self._current(i.path)
            except (ValueError, OSError):
                return False
            if self._committed(version, rel) != now:
                return False
        return True
