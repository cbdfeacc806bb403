"""One writer per results folder: a second process writing the same folder is refused with one line.

Every writer holds an exclusive ``flock`` on ``<out>/.writer.lock`` until its tables are written; a second writer
stops before writing anything with :class:`FolderBusyError` naming the holder, the kernel releases the lock however
the process ends, and :func:`holder` only looks. Details: docs/sweep.md, section "One writer per folder
(`akhcfs_sumo.sweep.lock`)".
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from akhcfs_sumo.errors import UserError
from akhcfs_sumo.provenance import now_iso

LOCK_FILE = ".writer.lock"
"""The lock file of a results folder."""

_HELD: dict[str, list[int]] = {}
"""locks held by this process: resolved folder -> [file descriptor, depth]"""


class FolderBusyError(UserError):
    """Another process is writing the folder (refused: wait for it, or write elsewhere)."""


def _read_holder(path: Path) -> dict[str, Any] | None:
    """The holder noted in a lock file (None if unreadable or empty: it is being written)."""
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) else None


def holder_text(info: dict[str, Any] | None) -> str:
    """``pid 123 on host h (akhcfs evaluate, since 2024-...)``, or ``another process`` if unknown."""
    if not info:
        return "another process"
    text = f"pid {info.get('pid', '?')} on host {info.get('host', '?')}"
    what = ", ".join(x for x in (f"akhcfs {info['command']}" if info.get("command") else "",
                                 f"since {info['started']}" if info.get("started") else "") if x)
    return text + (f" ({what})" if what else "")


def busy_message(out: Path, info: dict[str, Any] | None) -> str:
    """The one-line refusal of a second writer."""
    return (f"{out} is being written by {holder_text(info)}: wait for it to finish (a rerun then reuses its runs), "
            "or write elsewhere (--name / --out)")


def holder(out_dir: str | Path) -> dict[str, Any] | None:
    """The other process holding the folder's lock now (``{}`` if it has not noted itself yet), or None.

    Only looks (creates nothing).
    """
    path = Path(out_dir) / LOCK_FILE
    key = str(Path(out_dir).resolve())
    if key in _HELD:  # this process: no other one
        return None
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return _read_holder(path) or {}
        return None
    finally:
        os.close(fd)
    return None


def _acquire(path: Path, out: Path, command: str) -> int:
    """Open and lock the lock file (the same file as the path names, not one just removed); FolderBusyError if held."""
    for _ in range(50):
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise UserError(f"{out}: cannot lock {path.name} ({exc.strerror or exc})") from None
            info = None
            for _ in range(20):  # the holder writes its note right after locking
                info = _read_holder(path)
                if info:
                    break
                time.sleep(0.05)
            raise FolderBusyError(busy_message(out, info)) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)  # the holder removed the file between our open and lock: take the new one
    raise UserError(f"{out}: cannot take the lock {path.name} (it keeps being replaced)")


@contextlib.contextmanager
def folder_lock(out_dir: str | Path, command: str) -> Iterator[None]:
    """Hold the folder's writer lock for the block (the folder must exist); FolderBusyError if another has it."""
    out = Path(out_dir)
    key = str(out.resolve())
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield
        finally:
            _HELD[key][1] -= 1
        return
    path = out / LOCK_FILE
    try:
        fd = _acquire(path, out, command)
    except OSError as exc:
        raise UserError(f"{out}: cannot create the lock {path.name} ({exc.strerror or exc})") from None
    note = json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "command": command, "started": now_iso()})
    os.ftruncate(fd, 0)
    os.write(fd, note.encode())
    _HELD[key] = [fd, 1]
    try:
        yield
    finally:
        del _HELD[key]
        with contextlib.suppress(OSError):
            path.unlink()  # still locked: a process that opened it meanwhile sees another inode and retries
        os.close(fd)
