"""`tatic dataset generate` (and room for `tatic sim`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tatic.sim.config import load_config


def register(sub: Any) -> None:
    ds = sub.add_parser("dataset", help="simulated pHRI datasets")
    ds_sub = ds.add_subparsers(dest="dataset_command", metavar="SUBCOMMAND")
    gen = ds_sub.add_parser("generate", help="generate the ID or OOD split (MuJoCo + simulated "
                            "human), HDF5 episodes + manifest.json")
    gen.add_argument("--split", required=True, choices=["id", "ood"])
    gen.add_argument("--out", required=True, type=Path, help="output directory")
    gen.add_argument("--config", type=Path, default=None,
                     help="TOML overriding the shipped defaults (tatic/sim/configs/dataset.toml)")
    gen.add_argument("--episodes", type=int, default=None,
                     help="only the first N episodes of the split (the split plan is unchanged)")
    gen.add_argument("--seed", type=int, default=None, help="overrides [dataset] seed")
    gen.add_argument("--workers", type=int, default=1, help="parallel processes")
    gen.add_argument("--shard", default=None, metavar="I/N",
                     help="generate trajectories with index %% N == I (disjoint slices)")
    gen.add_argument("--quiet", action="store_true", help="no progress on stderr")
    gen.set_defaults(handler=_generate)
    ds.set_defaults(handler=lambda a: (ds.print_help(), 2)[1])


def _generate(args: argparse.Namespace) -> int:
    import dataclasses

    from tatic.sim import dataset

    cfg = load_config(args.config)
    if args.seed is not None:
        cfg = dataclasses.replace(cfg, dataset=dataclasses.replace(cfg.dataset, seed=args.seed))
    shard = dataset.parse_shard(args.shard)
    summary = dataset.generate(cfg, args.split, args.out, episodes=args.episodes,
                               workers=args.workers, shard=shard, progress=not args.quiet)
    n = len(summary["episodes"])
    rt = summary["realtime_factor_per_core"]
    mb = summary["bytes"] / 1e6
    print(f"wrote {n} episodes to {args.out} ({mb:.1f} MB, "
          f"{rt:.1f}x real time per core)" if rt else f"wrote {n} episodes to {args.out}",
          file=sys.stderr)
    return 0
