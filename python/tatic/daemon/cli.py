"""`tatic daemon` (also `tatic-daemon`) and `tatic demo`."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any

from tatic.errors import TaticError


def _daemon_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", help="TOML file over the shipped defaults (docs/daemon.md)")
    p.add_argument("--listen", action="append", metavar="tcp/127.0.0.1:PORT",
                   help="listen endpoint (repeatable; replaces the config's)")
    p.add_argument("--connect", action="append", metavar="tcp/127.0.0.1:PORT",
                   help="connect endpoint (repeatable; replaces the config's)")
    p.add_argument("--robot", help="robot name: keys live under tatic/ROBOT/ (the {prefix} "
                   "above; default arm0)")
    p.add_argument("--engine", choices=("auto", "model", "rule"), help="intent engine")
    p.add_argument("--model", help="intent model file (default: the shipped one)")
    p.add_argument("--task", help="a tatic.task/1 JSON file (else it arrives on {prefix}/task)")
    p.add_argument("--events", help="also append every intent event to this JSON-lines file")


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    svc: dict[str, Any] = {}
    net: dict[str, Any] = {}
    if args.listen:
        net["listen"] = args.listen
    if args.connect:
        net["connect"] = args.connect
        if not args.listen:
            net["listen"] = []
    for key, val in (("robot", args.robot), ("engine", args.engine), ("model", args.model),
                     ("task_file", args.task), ("log_events", args.events)):
        if val is not None:
            svc[key] = val
    out: dict[str, Any] = {}
    if svc:
        out["service"] = svc
    if net:
        out["network"] = net
    return out


def run_daemon(args: argparse.Namespace) -> int:
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon

    cfg = load_config(args.config, _overrides(args))
    d = Daemon(cfg)
    d.start()
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    st = d.status()
    print(f"tatic daemon: {d.prefix} on {', '.join(cfg.network.listen + cfg.network.connect)}"
          f", engine {st['model_id']}" + (f" (degraded: {'; '.join(st['degraded'])})"
                                          if st["degraded"] else ""), flush=True)
    if d.ros2 is not None:
        print(f"tatic daemon: ROS 2 topics under {d.ros2.node.info.namespace} (domain "
              f"{cfg.ros2.domain_id}, {cfg.ros2.distro}) via rmw_zenoh's formats", flush=True)
    # The main thread supervises the worker and timer threads: a failure holds the robot
    # and exits EXIT_FAILED, so that a supervisor restarts the service.
    code = d.supervise(done)
    c = d.c
    print(f"tatic daemon: stopped after {c.processed} samples, {c.semantic_steps} semantic "
          f"steps, {c.commits} commits, drops {c.queue_drops}"
          + (f"; FAILED: {d.failure}" if d.failure else ""), flush=True)
    return code


def run_demo(args: argparse.Namespace) -> int:
    from tatic.daemon.demo import default_out, demo

    if args.seeds is not None:
        if args.ignore_commands or args.video:
            print("tatic demo: error: --seeds pools judged runs; not with --ignore-commands "
                  "or --video", file=sys.stderr)
            return 2
        if args.seeds < 1:
            print("tatic demo: error: --seeds must be >= 1", file=sys.stderr)
            return 2
    elif args.resume:
        print("tatic demo: error: --resume goes with --seeds", file=sys.stderr)
        return 2
    # The shipped TCN by default (ahead of the rule engine in the closed loop, docs/daemon.md);
    # a named model is run by the model engine, and naming it with --engine rule is a mistake.
    engine = args.engine or "model"
    if args.model and engine == "rule":
        print("tatic demo: error: --model needs --engine model or auto", file=sys.stderr)
        return 2
    if args.seeds is not None:
        from tatic.daemon.closed_loop import run

        first = args.seed if args.seed is not None else 0
        out = args.out or f"tatic-out/closed-loop-{engine}-seeds{first}-{first + args.seeds - 1}"
        return run(first, args.seeds, out, scenario=args.scenario, engine=engine,
                   model=args.model, robot=args.robot, resume=args.resume,
                   config=args.config)
    out = args.out if args.out is not None else default_out(args.scenario, args.seed, args.robot)
    return demo(args.scenario, args.seed, out, quiet=args.quiet,
                ignore_commands=args.ignore_commands, engine=engine, model=args.model,
                video=args.video, robot=args.robot, config=args.config)


_DAEMON_DESC = """the tatic service: state in, intent and commands out, over Zenoh.

{prefix} is the robot's key prefix, tatic/ROBOT (tatic/arm0 by default; --robot, or
[service] prefix in the config). The daemon reads {prefix}/state and {prefix}/task,
publishes {prefix}/intent, {prefix}/command and {prefix}/contact, answers queries on
{prefix}/status and holds the liveliness token {prefix}/alive/daemon (docs/daemon.md)."""

_DEMO_DESC = """Run `tatic daemon` and `tatic sim` as two processes on loopback: the simulated arm
plays a scenario's corrections, the daemon reads them and adapts the arm, and the run is
scored against what the scenario intended. Writes index.html (the report), summary.json,
the streams (events.jsonl, contact.jsonl, demo.mcap) and the two logs to the report
directory. Simulated data only."""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("daemon", help="the tatic service: state in, intent and commands "
                              "out, over Zenoh (loopback)", description=_DAEMON_DESC,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    _daemon_args(p)
    p.set_defaults(handler=run_daemon)
    d = subparsers.add_parser("demo", help="closed loop on loopback: `tatic sim` + `tatic "
                              "daemon` play a scenario, then a report", description=_DEMO_DESC,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    d.add_argument("--scenario", help="scenario TOML (default: the shipped one)")
    d.add_argument("--seed", type=int, default=None,
                   help="the seed the scenario's person draws from (default 0)")
    d.add_argument("--resume", action="store_true",
                   help="with --seeds: reuse each run already in OUT that this same commit "
                   "(clean checkout), engine, model, scenario and robot made, so an "
                   "interrupted evaluation goes on where it stopped")
    d.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="the closed-loop evaluation: N runs, seeds S..S+N-1 (S = --seed, "
                   "default 0), pooled into OUT/closed_loop.{json,md} (success, commit "
                   "accuracy, per operator, with 95 %% intervals; each run's report in "
                   "OUT/seed-S; default OUT tatic-out/closed-loop-ENGINE-seedsA-B)")
    d.add_argument("--out", default=None,
                   help="report directory (default: tatic-out/demo, or tatic-out/demo-seedS "
                   "with --seed S, tatic-out/demo-NAME for --scenario NAME.toml, so that "
                   "each run keeps its report)")
    d.add_argument("--engine", choices=("auto", "model", "rule"), default=None,
                   help="the daemon's intent engine: model (default) = the shipped TCN "
                   "(trained on 20,000 simulated episodes; closed loop on 300 corrections of "
                   "fresh seeds 0.87 of commits right, success 0.82, 0.87 on the decision "
                   "each push ends with, against the rule engine's 0.81 / 0.71 on the same "
                   "seeds: docs/daemon.md); rule = "
                   "the rule engine fitted on "
                   "benchmark v3's estimated features; auto = the model if it loads, else "
                   "the rule")
    d.add_argument("--model", help="intent model file for the daemon (default: the shipped one)")
    d.add_argument("--config", metavar="TOML",
                   help="daemon config for the daemon, over the shipped defaults (as `tatic "
                   "daemon --config`), e.g. a [revise] table to try in the closed loop; with "
                   "--seeds it is part of what --resume checks")
    d.add_argument("--robot", choices=("sim", "franky-sim"), default="sim",
                   help="sim (default): tatic sim's simulated Panda, lockstep; franky-sim: "
                   "franky-sim's FR3 behind the libfranka protocol, driven by `tatic driver "
                   "franka` in real time (pip install '.[franka-sim]'); the report marks the "
                   "FR3 as another robot than the Panda the shipped model was trained on "
                   "(docs/franka.md)")
    d.add_argument("--ignore-commands", action="store_true",
                   help="the robot ignores adaptation commands (a control run)")
    d.add_argument("--quiet", action="store_true",
                   help="print only errors (not the daemon's and sim's lines, nor the summary)")
    d.add_argument("--video", action="store_true",
                   help="also render the run offscreen (MuJoCo, MUJOCO_GL=egl or osmesa) to "
                   "video.webp, shown in index.html: the push as an arrow, the committed "
                   "operator as a caption (about 30 s more; skipped with a note where there "
                   "is no OpenGL)")
    d.set_defaults(handler=run_demo)


def daemon_main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tatic-daemon", description=_DAEMON_DESC,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    _daemon_args(parser)
    args = parser.parse_args(argv)
    try:
        return run_daemon(args)
    except TaticError as exc:
        print(f"tatic-daemon: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(daemon_main())
