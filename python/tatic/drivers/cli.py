"""`tatic driver franka`: a real arm as a tatic robot process (see tatic.drivers.franka)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import Any

from tatic import config as tconfig


def default_config_path() -> Path:
    return Path(__file__).resolve().parent / "franka.toml"


def load_franka_config(path: str | None, overrides: dict[str, Any]) -> Any:
    from tatic.drivers.franka import FrankaConfig

    data = tconfig.load_toml(default_config_path())
    if path:
        data = tconfig.merge(data, tconfig.load_toml(path))
    data = tconfig.merge(data, overrides)
    return tconfig.from_dict(FrankaConfig, data, "driver")


def run_franka(args: argparse.Namespace) -> int:
    from tatic.drivers.franka import DriverFault, FrankaDriver

    ov: dict[str, Any] = {}
    if args.robot_ip:
        ov["robot_ip"] = args.robot_ip
    if args.connect:
        ov["network"] = {"connect": args.connect, "listen": []}
    if args.robot:
        ov["robot"] = args.robot
    if args.realtime:
        ov["realtime"] = args.realtime
    cfg = load_franka_config(args.config, ov)
    drv = FrankaDriver(cfg, progress=not args.quiet)
    # SIGTERM (a supervisor) and SIGINT (a person) both end in the same clean stop: the torque
    # loop ramps into damping and the arm comes to rest before the process exits.
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: drv.stop.set())
    try:
        summary = drv.run(args.duration)
    except DriverFault as exc:
        print(f"tatic driver franka: error: {exc}", file=sys.stderr, flush=True)
        if args.summary:
            Path(args.summary).write_text(json.dumps({"error": str(exc), "code": exc.code,
                                                      "counts": drv.counts}, indent=1))
        return exc.code
    if args.summary:
        Path(args.summary).write_text(json.dumps(summary, indent=1))
    if not args.quiet:
        print(f"driver: stopped cleanly after {summary['wall_s']:.1f} s; "
              f"{summary['counts']['states']} state records", flush=True)
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("driver", help="a real arm as a tatic robot process")
    sub = p.add_subparsers(dest="driver", metavar="ROBOT", required=True)
    f = sub.add_parser("franka", help="Franka FR3 over libfranka (pip install 'tatic[franka]')")
    f.add_argument("--robot-ip", help="the arm's FCI address (the controller's IP)")
    f.add_argument("--config", help="TOML over the shipped defaults (drivers/franka.toml)")
    f.add_argument("--connect", action="append", metavar="tcp/127.0.0.1:PORT",
                   help="Zenoh endpoint of the daemon (or a router)")
    f.add_argument("--robot", help="robot name: the key prefix is tatic/<robot>")
    f.add_argument("--realtime", choices=("enforce", "ignore"),
                   help="ignore: no real-time kernel (a simulator only)")
    f.add_argument("--duration", type=float, help="stop cleanly after this many seconds")
    f.add_argument("--summary", help="write counts (or the fault) as JSON here")
    f.add_argument("--quiet", action="store_true")
    f.set_defaults(handler=run_franka)
