"""``akhcfs export-policy``: an actor trained elsewhere as the policy file of td3 / hcfs / akhcfs.

The source's kind is read from the file (:func:`akhcfs_sumo.export.file_kind`): a Stable-Baselines3 ``.zip``
(:func:`~akhcfs_sumo.export.export_sb3`), a TD3 checkpoint of this package (:meth:`~akhcfs_sumo.agents.td3.
TD3Agent.load`, then :func:`~akhcfs_sumo.export.export_td3_agent`) or a torch ``state_dict`` of an MLP
(:func:`~akhcfs_sumo.export.read_state_dict_mlp`, with ``--activation``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from akhcfs_sumo.agents.td3 import TD3Agent
from akhcfs_sumo.config import build_config
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.export import (
    ExportError,
    export_mlp,
    export_sb3,
    export_td3_agent,
    file_kind,
    policy_summary,
    read_state_dict_mlp,
)


def run(args: argparse.Namespace) -> int:
    """Export ``args.source`` to ``args.out``; print what was written."""
    out = Path(args.out)
    if out.exists() and not args.force:
        raise UserError(f"--out {out} exists; use --force to replace it")
    if out.suffix.lower() != ".pt":
        raise UserError(f"--out {out}: a policy file is a torch file; name it with the extension .pt")
    kind = file_kind(args.source)
    if kind != "torch" and args.activation is not None:
        raise UserError(f"--activation applies to a state_dict MLP; {args.source} is {_KINDS[kind]}, which says "
                        "its activation")
    if kind != "torch" and args.act_bound is not None:
        raise UserError(f"--act-bound applies to a state_dict MLP; {args.source} is {_KINDS[kind]}, which holds "
                        "its action bounds")
    if kind == "policy":
        raise ExportError(f"{args.source} is already a policy file: run it with --policy {args.source}")
    if kind == "sb3":
        p = export_sb3(out, args.source, obs=args.obs)
    elif kind == "td3":
        p = export_td3_agent(out, TD3Agent.load(args.source), obs=args.obs, meta={"checkpoint": str(args.source)})
    else:
        if args.activation is None:
            raise UserError(f"{args.source} is a state_dict: give --activation tanh or relu (what its forward applies "
                            "between the Linear layers; the output is tanh)")
        bound = args.act_bound if args.act_bound is not None else build_config(None).av.a_bound
        if not bound > 0:
            raise UserError(f"--act-bound {bound}: must be > 0")
        ws, bs = read_state_dict_mlp(args.source)
        p = export_mlp(out, ws, bs, args.activation, -bound, bound, obs=args.obs,
                       meta={"source": "torch state_dict", "file": Path(args.source).name})
    print(f"export-policy: {args.source} ({_KINDS[kind]}) -> {p}: {policy_summary(p)}; run it with "
          f"`akhcfs experiment --controller td3 --policy {p}`")
    return 0


_KINDS = {"sb3": "a Stable-Baselines3 model", "td3": "a TD3 checkpoint", "policy": "a policy file",
          "torch": "a torch state_dict"}
"""how the message names each kind of source"""
