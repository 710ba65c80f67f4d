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


def run_replay(args: argparse.Namespace) -> int:
    from tatic.errors import TaticError
    from tatic.record.replay import replay

    if args.score:
        return run_rescore(args)
    if len(args.recording) != 1:
        raise TaticError("tatic replay takes one recording (several only with --score)")
    if args.out:
        raise TaticError("--out goes with --score")
    t0 = time.monotonic()
    r = replay(args.recording[0], args.config, args.engine, args.model)
    if args.events:
        with open(args.events, "w") as fh:
            for ev in r.replayed:
                fh.write(json.dumps(ev, separators=(",", ":")) + "\n")
    verdict = "identical to the recording (apart from latency_ms, stream)" if r.identical else \
        f"DIFFERENT from the recording: {len(r.mismatches)} difference(s)"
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
    r = subparsers.add_parser("replay", help="run the daemon's pipeline offline on a "
                              "recording and compare the intent streams",
                              description="Feed a recording's state and task through the "
                              "daemon's pipeline (offline, in order) and check that the intent "
                              "events come out as recorded. Exit 1 if they differ.")
    r.add_argument("recording", nargs="+",
                   help="an .mcap file from `tatic record` or `tatic demo`; with --score, "
                        "tatic demo runs (their directories, or a `--seeds` evaluation's OUT)")
    r.add_argument("--config", help="daemon TOML config (as the recorded daemon had)")
    r.add_argument("--engine", choices=("auto", "model", "rule"),
                   help="intent engine (default: the recording's, else auto)")
    r.add_argument("--model", help="intent model file (default: the recording's, else the "
                   "shipped one)")
    r.add_argument("--events", help="also write the replayed events to this JSON-lines file")
    r.add_argument("--score", action="store_true",
                   help="re-read the recorded pushes of tatic demo runs with this engine/model "
                        "and score each commit against the scripted correction (sim.json), "
                        "beside the recording's own reads: commit accuracy only, offline")
    r.add_argument("--out", help="with --score: write rescore.json and rescore.md here")
    r.set_defaults(handler=run_replay)
