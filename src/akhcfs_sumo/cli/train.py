"""``akhcfs train``: train the TD3 car-following policy and export it (``make train``).

The command asks torch for one intra-op thread and flushed subnormals (:func:`akhcfs_sumo.agents.td3.
configure_torch`): the agent itself changes no process-wide setting.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from akhcfs_sumo.agents.td3 import configure_torch
from akhcfs_sumo.config import apply_overrides, build_config, from_dict, read_yaml
from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.errors import ConfigError, UserError
from akhcfs_sumo.train import TrainConfig, Trainer, export_policy


def run(args: argparse.Namespace) -> int:
    """Train the TD3 car-following policy; export it to controllers/td3_policy.pt."""
    tpath = Path(args.train_config)
    data = read_yaml(tpath).get("train", {}) if tpath.is_file() else {}
    if tpath.is_file() and set(read_yaml(tpath)) - {"train"}:
        raise ConfigError(f"{tpath}: unknown top-level key(s) {sorted(set(read_yaml(tpath)) - {'train'})}")
    tcfg = from_dict(TrainConfig, apply_overrides(data, args.train_overrides), prefix="train")
    extra = ([f"total_steps={args.steps}"] if args.steps is not None else []) + (
        [f"seed={args.seed}"] if args.seed is not None else [])
    if extra:
        tcfg = from_dict(TrainConfig, apply_overrides(data, [*args.train_overrides, *extra]), prefix="train")
    cfg = build_config(None, args.config, args.overrides)
    cat = load_data(args.data)
    out = Path(args.out)
    configure_torch(threads=1, flush_denormal=True)  # tiny networks: one thread is fastest (docs/td3.md)
    trainer = Trainer(tcfg, cfg, cat, out, progress=not args.no_progress)
    if args.resume:
        trainer.resume()
    elif (out / "trainer_state.json").exists() and not args.force:
        raise UserError(f"{out} already holds a training; use --resume to continue it or --force to restart")
    trainer.train()
    if args.export:
        best = out / "best_policy.pt"
        if args.select == "best" and best.is_file():  # the policy of the best held-back evaluation
            Path(args.export).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(best, args.export)
            p = Path(args.export)
        else:
            p = export_policy(trainer, Path(args.export))

        for f in ("learning_curve.png", "train_log.csv", "train.json"):
            if (out / f).is_file():
                shutil.copy(out / f, Path(args.export).with_name(f"td3_{f}"))
        print(f"policy written to {p}")
    last = trainer.log[-1] if trainer.log else {}
    print(f"trained {trainer.agent.env_steps} steps in {trainer.wall_s:.0f} s; last evaluation: return "
          f"{last.get('eval_mean_return', float('nan')):.2f}, collisions {last.get('eval_collisions', 0):.0f}")
    return 0
