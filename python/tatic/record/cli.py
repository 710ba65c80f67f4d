"""`tatic record` and `tatic replay`."""

from __future__ import annotations

import argparse
import json
import signal
import threading
import time
from typing import Any


def run_record(args: argparse.Namespace) -> int:
    from tatic.protocol.net import open_session
    from tatic.record.recorder import Recorder

    prefix = args.prefix or f"tatic/{args.robot}"
    z = open_session(args.listen or [], args.connect or [])
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    rec = Recorder(z, prefix, args.out, status_period_s=args.status_period)
    print(f"tatic record: {prefix}/** -> {args.out} (Ctrl-C to stop)", flush=True)
    try:
        done.wait(args.duration if args.duration > 0 else None)
    finally:
        rec.close()
        z.close()
    n = sum(rec.mcap.counts.values())
    print(f"tatic record: {n} messages written to {args.out}", flush=True)
    return 0


def run_rescore(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tatic.record.rescore import markdown, rescore

    t0 = time.monotonic()
    res = rescore(args.recording, args.config, args.engine, args.model)
    text = markdown(res)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "rescore.json").write_text(json.dumps(res, indent=1) + "\n")
        (out / "rescore.md").write_text(text)
    print(text, end="")
    print(f"tatic replay --score: {res['corrections']} pushes of {res['runs']} runs re-read in "
          f"{time.monotonic() - t0:.1f} s" + (f"; wrote {args.out}/rescore.json" if args.out
                                              else ""), flush=True)
    return 0


def run_live_replay(args: argparse.Namespace) -> int:
    from tatic.errors import TaticError
    from tatic.record.live import live_replay
    from tatic.record.mcap_file import read_metadata

    given = [f"--{k}" for k in ("config", "engine", "model") if getattr(args, k)]
    if given:
        raise TaticError(f"{', '.join(given)}: the running daemon's own apply when replaying "
                         "into it (--connect/--listen); start it with the recording's")
    path = args.recording[0]
    meta = read_metadata(path)
    if meta.get("engine"):
        print(f"tatic replay: the recording's daemon ran engine {meta['engine']}"
              + (f", model {meta['model']}" if meta.get("model") else ""), flush=True)
    r = live_replay(path, args.listen or [], args.connect or [], args.pace, args.speed,
                    args.timeout, progress=lambda s: print(s, flush=True))
    verdict = _events_and_verdict(args.events, r)
    print(f"tatic replay: {r.states} state messages fed ({r.pace}), {len(r.replayed)} intent "
          f"events from the daemon, {verdict}; {r.wall_s:.1f} s"
          + (f"; {r.unacked} message(s) not acknowledged" if r.unacked else ""), flush=True)
    for line in r.mismatches[:10]:
        print(f"  {line}", flush=True)
    return 0 if r.identical or not r.recorded else 1


def _events_and_verdict(events: str | None, r: Any) -> str:
    """Write the replayed intent events (JSON lines) where --events asks; the verdict's words."""
    if events:
        with open(events, "w") as fh:
            for ev in r.replayed:
                fh.write(json.dumps(ev, separators=(",", ":")) + "\n")
    return ("identical to the recording (apart from latency_ms, stream)" if r.identical else
            f"DIFFERENT from the recording: {len(r.mismatches)} difference(s)")


def run_replay(args: argparse.Namespace) -> int:
    from tatic.errors import TaticError
    from tatic.record.replay import replay

    live = bool(args.connect or args.listen)
    if args.score:
        if live:
            raise TaticError("--score replays offline: drop --connect/--listen")
        return run_rescore(args)
    if len(args.recording) != 1:
        raise TaticError("tatic replay takes one recording (several only with --score)")
    if args.out:
        raise TaticError("--out goes with --score")
    if live:
        return run_live_replay(args)
    if args.pace != "auto" or args.speed != 1.0:
        raise TaticError("--pace and --speed go with --connect/--listen (a running daemon)")
    t0 = time.monotonic()
    r = replay(args.recording[0], args.config, args.engine, args.model)
    verdict = _events_and_verdict(args.events, r)
    print(f"tatic replay: {r.states} state messages, engine {r.model_id}, "
          f"{len(r.replayed)} intent events replayed, {verdict}; "
          f"{time.monotonic() - t0:.1f} s", flush=True)
    for line in r.mismatches[:10]:
        print(f"  {line}", flush=True)
    return 0 if r.identical or not r.recorded else 1


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("record", help="write every message under a prefix to MCAP "
                              "(Foxglove-readable)", description="Record a tatic session: "
                              "state, command, intent, contact, task and the polled status.")
    p.add_argument("--out", required=True, help="the .mcap file to write")
    p.add_argument("--connect", action="append", metavar="tcp/127.0.0.1:PORT",
                   help="endpoint of the daemon or router to join (repeatable)")
    p.add_argument("--listen", action="append", metavar="tcp/127.0.0.1:PORT",
                   help="listen endpoint (repeatable)")
    p.add_argument("--robot", default="arm0", help="robot name: records tatic/ROBOT/**")
    p.add_argument("--prefix", help="key prefix to record instead of tatic/ROBOT")
    p.add_argument("--duration", type=float, default=0.0,
                   help="stop after this many seconds (default 0: until Ctrl-C)")
    p.add_argument("--status-period", type=float, default=1.0,
                   help="poll the daemon's status every this many seconds (0: never)")
    p.set_defaults(handler=run_record)
    r = subparsers.add_parser("replay", help="feed a recording to the daemon's pipeline "
                              "(offline, or a running daemon) and compare the intent streams",
                              description="Feed a recording's state and task through the "
                              "daemon's pipeline and check that the intent events come out as "
                              "recorded; exit 1 if they differ. Offline by default (the "
                              "daemon's code in this process, in order, as fast as it runs); "
                              "with --connect/--listen, into a running `tatic daemon` over "
                              "Zenoh, as the robot would, in lockstep or in real time.")
    r.add_argument("recording", nargs="+",
                   help="an .mcap file from `tatic record` or `tatic demo`; with --score, "
                        "tatic demo runs (their directories, or a `--seeds` evaluation's OUT)")
    r.add_argument("--config", help="offline: daemon TOML config (as the recorded daemon had)")
    r.add_argument("--engine", choices=("auto", "model", "rule"),
                   help="offline: intent engine (default: the recording's, else auto)")
    r.add_argument("--model", help="offline: intent model file (default: the recording's, else "
                   "the shipped one)")
    r.add_argument("--events", help="also write the replayed events to this JSON-lines file")
    r.add_argument("--connect", action="append", metavar="tcp/127.0.0.1:PORT",
                   help="replay into the running daemon at this endpoint (repeatable): it "
                        "gets the recorded task and state on the recording's prefix, and "
                        "its own config, engine and model apply (start it fresh, as recorded)")
    r.add_argument("--listen", action="append", metavar="tcp/127.0.0.1:PORT",
                   help="listen endpoint for a daemon that connects (repeatable)")
    r.add_argument("--pace", choices=("auto", "lockstep", "realtime"), default="auto",
                   help="into a running daemon: lockstep waits for the daemon's ack of every "
                        "state message (a lockstep robot's recording, e.g. tatic demo's); "
                        "realtime sends at the pace of the robot's clock (the records' stamps), "
                        "without waiting; auto "
                        "(default): the recording's own")
    r.add_argument("--speed", type=float, default=1.0,
                   help="with --pace realtime: this many times the recorded pace (default 1)")
    r.add_argument("--timeout", type=float, default=20.0,
                   help="into a running daemon: seconds to wait for it to answer (default 20)")
    r.add_argument("--score", action="store_true",
                   help="re-read the recorded pushes of tatic demo runs with this engine/model "
                        "and score each commit against the scripted correction (sim.json), "
                        "beside the recording's own reads: commit accuracy only, offline")
    r.add_argument("--out", help="with --score: write rescore.json and rescore.md here")
    r.set_defaults(handler=run_replay)
