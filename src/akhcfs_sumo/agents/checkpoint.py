"""TD3 checkpoint files: reading, checking a file against the agent it is loaded into, content digests."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import torch

from akhcfs_sumo.agents.td3_config import CHECKPOINT_FORMAT, CHECKPOINT_VERSION, TD3Config
from akhcfs_sumo.errors import CheckpointError


def _one_line(exc: BaseException) -> str:
    """First line of an exception message, at most 200 characters, with its type when it says nothing."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    text = text[:200]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _digest(obj: Any) -> str:
    """sha256 over a canonical traversal of nested dicts / lists / tensors / plain values."""
    h = hashlib.sha256()

    def walk(o: Any) -> None:
        if isinstance(o, torch.Tensor):
            t = o.detach().contiguous()
            h.update(f"T{t.dtype}{tuple(t.shape)}".encode())
            h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
        elif isinstance(o, dict):
            h.update(b"{")
            for k in sorted(o, key=repr):
                h.update(repr(k).encode())
                walk(o[k])
            h.update(b"}")
        elif isinstance(o, (list, tuple)):
            h.update(b"[")
            for v in o:
                walk(v)
            h.update(b"]")
        else:
            h.update(f"{type(o).__name__}:{o!r};".encode())

    walk(obj)
    return h.hexdigest()


def read_verified(p: Path, fmt: str, version: int, what: str) -> dict[str, Any]:
    """Verified ``state`` dict of a checkpoint of format ``fmt`` / ``version``; CheckpointError naming ``p``.

    ``what`` names the kind of checkpoint in the messages (the TD3 agent's and the SB3 peer's share this reader).
    """
    if not p.is_file():
        raise CheckpointError(f"checkpoint {p}: no such file")
    try:
        payload = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types (RuntimeError, UnpicklingError, KeyError, EOFError...)
        raise CheckpointError(f"checkpoint {p}: not a readable torch checkpoint, corrupt or truncated "
                              f"({_one_line(exc)})") from None
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        raise CheckpointError(f"checkpoint {p}: not a {what} checkpoint (no format marker '{fmt}')")
    if payload.get("version") != version:
        raise CheckpointError(f"checkpoint {p}: layout version {payload.get('version')!r}, this code reads "
                              f"{version}")
    state = payload.get("state")
    if not isinstance(state, dict) or payload.get("checksum") != _digest(state):
        raise CheckpointError(f"checkpoint {p}: checksum mismatch, the file is corrupt")
    return state


def _read_checkpoint(p: Path) -> dict[str, Any]:
    """Verified ``state`` dict of a TD3 checkpoint; CheckpointError naming ``p`` and the problem."""
    return read_verified(p, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "TD3 agent")


def _check_match(p: Path, f_obs: int, f_act: int, f_cfg: TD3Config, obs_dim: int | None,
                 act_dim: int | None, cfg: TD3Config | None) -> None:
    """CheckpointError naming what differs between the file and the expectation."""
    diffs = []
    if obs_dim is not None and obs_dim != f_obs:
        diffs.append(f"obs_dim {f_obs} in the file, {obs_dim} expected")
    if act_dim is not None and act_dim != f_act:
        diffs.append(f"act_dim {f_act} in the file, {act_dim} expected")
    if cfg is not None:
        a, b = f_cfg.to_dict(), cfg.to_dict()
        diffs += [f"{k} {a[k]} in the file, {b[k]} expected" for k in a if a[k] != b[k]]
    if diffs:
        raise CheckpointError(f"checkpoint {p}: does not match this agent: " + "; ".join(diffs))

