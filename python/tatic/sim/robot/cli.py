"""`tatic sim`: the MuJoCo robot process (see tatic.sim.robot.process)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from tatic import config as tconfig


def default_config_path() -> Path:
    return Path(__file__).resolve().parent / "robot.toml"


def load_sim_config(path: str | None, overrides: dict[str, Any]) -> Any:
    from tatic.sim.robot.process import SimConfig

    data: dict[str, Any] = {}
    p = default_config_path()
    if p.is_file():
        data = tconfig.load_toml(p)
    if path:
        data = tconfig.merge(data, tconfig.load_toml(path))
    data = tconfig.merge(data, overrides)
    return tconfig.from_dict(SimConfig, data)


def check_scenario(scenario: str | None, config: str | None, ov: dict[str, Any]) -> int:
    """`tatic sim --check`: validate the scenario (and the sim config) without starting the
    simulator; one error line with one prefix, so `tatic demo` can check before it starts
    any process (the daemon side may not import tatic.sim)."""
    import sys

    from tatic.errors import TaticError
    from tatic.sim.robot.scenario import load_scenario

    name = scenario or "the shipped scenario"
    try:
        load_scenario(scenario)
    except TaticError as exc:
        msg = str(exc)
        for pre in ("config: ", "scenario: "):
            msg = msg.removeprefix(pre)
        msg = msg.replace("config file ", "file ", 1)
        print(f"scenario {name}: {msg}", file=sys.stderr)
        return 2
    load_sim_config(config, ov)
    return 0


def run_sim(args: argparse.Namespace) -> int:
    from tatic.sim.robot.process import RobotProcess
    from tatic.sim.robot.scenario import load_scenario

    ov: dict[str, Any] = {}
    if args.mode:
        ov["mode"] = args.mode
    if args.connect:
        ov["network"] = {"connect": args.connect, "listen": []}
    if args.robot:
        ov["robot"] = args.robot
    if args.ignore_commands:
        ov["ignore_commands"] = True
    if args.seed is not None:
        ov["seed"] = args.seed
    if args.check:
        return check_scenario(args.scenario, args.config, ov)
    if args.franky_sim:
        return run_franky_sim(args, ov)
    if args.listen:
        ov.setdefault("network", {})["listen"] = args.listen
    cfg = load_sim_config(args.config, ov)
    sc = load_scenario(args.scenario)
    proc = RobotProcess(cfg, sc, args.out, progress=not args.quiet)
    summary = proc.run()
    j = summary["jitter_ms"]
    jtxt = "" if j is None else (f", tick jitter p50 {j['p50']:.3f} ms p99 {j['p99']:.3f} ms "
                                 f"max {j['max']:.2f} ms")
    print(f"sim: done, {summary['samples']} samples ({summary['sim_time_s']:.1f} s simulated "
          f"in {summary['wall_s']:.1f} s wall, {summary['mode']}){jtxt}; corrections "
          f"{len(summary['corrections'])}/{len(sc.correction)}", flush=True)
    if args.summary:
        Path(args.summary).write_text(json.dumps({k: summary[k] for k in (
            "mode", "samples", "sim_time_s", "wall_s", "jitter_ms", "counts")}, indent=1))
    return 0


def run_franky_sim(args: argparse.Namespace, ov: dict[str, Any]) -> int:
    """`tatic sim --franky-sim`: franky-sim's FR3 (for `tatic driver franka`) and the person."""
    from tatic.errors import TaticError
    from tatic.sim.robot.franky_world import run_world
    from tatic.sim.robot.scenario import load_scenario

    if args.mode or args.ignore_commands:
        raise TaticError("--franky-sim runs in real time and the driver executes every command: "
                         "no --mode, no --ignore-commands")
    cfg = load_sim_config(args.config, ov)
    net = cfg.network
    return run_world(load_scenario(args.scenario), tuple(net.connect),
                     tuple(args.listen or ()), cfg.key_prefix, cfg.seed, args.out,
                     progress=not args.quiet)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("sim", help="the MuJoCo robot process (state out, commands in)")
    p.add_argument("--config", help="TOML over the shipped defaults (sim/robot/robot.toml)")
    p.add_argument("--scenario", help="scenario TOML (default: the shipped one)")
    p.add_argument("--mode", choices=("lockstep", "realtime"))
    p.add_argument("--connect", action="append", metavar="tcp/127.0.0.1:PORT")
    p.add_argument("--listen", action="append", metavar="tcp/127.0.0.1:PORT",
                   help="also listen here (with --franky-sim: where the driver connects, so "
                   "that the person sees the arm's state)")
    p.add_argument("--franky-sim", action="store_true",
                   help="the arm is franky-sim's FR3 behind the libfranka protocol, driven by "
                   "`tatic driver franka` (prints READY <ip>); this process plays the "
                   "scenario's person on it (pip install 'tatic[franka-sim]')")
    p.add_argument("--robot")
    p.add_argument("--seed", type=int, help="the seed the scenario's person draws from "
                   "(which person of the cast, and every draw of each push)")
    p.add_argument("--out", help="write sim_log.npz and sim.json here")
    p.add_argument("--ignore-commands", action="store_true",
                   help="run the nominal segments only (a robot that ignores tatic)")
    p.add_argument("--summary", help="write a short JSON summary (jitter, counts) here")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--check", action="store_true",
                   help="only validate the scenario and config, then exit (0: valid)")
    p.set_defaults(handler=run_sim)


