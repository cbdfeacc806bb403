"""Atomic file writes, used by every module that writes a result, a record, a catalogue or a policy.

A write goes to a temporary file in the target's folder (``.<name>.<random>.tmp``), is flushed and fsynced, gets
the permissions a plain ``open`` would give it, and is renamed over the target: a reader sees the old file or the
new one, never a part of it, and a killed writer leaves only a temporary file (which the sweep removes).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (same-folder temp file, fsync, rename); creates the folder."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically; creates the folder."""
    atomic_write_bytes(path, text.encode())


def json_default(o: Any) -> Any:
    """JSON encoder for what the standard one refuses: numpy arrays and scalars (as lists / numbers), else str."""
    if hasattr(o, "tolist"):
        return o.tolist()
    if hasattr(o, "item"):
        return o.item()
    return str(o)


def json_text(data: Any, pretty: bool = True) -> str:
    """``data`` as JSON: indented with a final newline (``pretty``) or compact on one line."""
    if pretty:
        return json.dumps(data, indent=2, default=json_default) + "\n"
    return json.dumps(data, default=json_default, separators=(",", ":"))


def atomic_write_json(path: str | Path, data: Any, pretty: bool = True) -> None:
    """Write ``data`` as JSON (see :func:`json_text`) to ``path`` atomically."""
    atomic_write_text(path, json_text(data, pretty))
