"""Records of the versions before content keys: adopted where their inputs provably were the files read now.

Before key version 2 (:mod:`akhcfs_sumo.sweep.keys`) a run's key named its policy by path and training record,
not by content, so such a record cannot say by itself which weights it ran. It can through git: every record
notes the code version that wrote it (``info.code_version``), and a folder of committed results is written by a
clean one only (:func:`~akhcfs_sumo.provenance.check_clean_for_committed`). A record under a task's
:attr:`~akhcfs_sumo.sweep.tasks.Task.legacy_key` is adopted (rewritten under the new key, the old file removed;
:meth:`~akhcfs_sumo.sweep.results.RecordStore.adopt`) when

* the controller reads no file (CACC: nothing but the configuration, which both keys hold by value), or
* the record's code version is a clean commit of this repository and every file the controller reads now (policy,
  plugin source) is tracked at that commit with exactly the bytes it has now (git's blob id).

Any other record of the old form (a dirty version, an untracked policy, a policy changed since, no git) is left
alone and its run runs again under the new key.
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
