"""A bounded soak: one `tatic daemon` (rule engine) and `tatic sim` in real time at 1 kHz, with
the scenario's simulated person correcting every few seconds, over loopback Zenoh.

    nice -n 10 python tests/soak.py --minutes 10 [--json report.json]

The sim plays the shipped scenario with seed 0, 1, 2, ... one after the other (each run is a
new robot stream for the same daemon, which stays up the whole time). Every `poll_s` the
daemon's RSS (/proc) and status are sampled. The report: RSS growth after the warm-up,
samples dropped (queue drops, malformed, non-finite), samples lost on the way (seq holes),
gaps, samples late (processed > 20 ms after
arrival), the semantic step's p99 per poll, commits, and the longest time `processed` did
not grow while state was due (a stall;
not counted in the first SIM_START_S of each sim run). docs/reliability.md ("Soak") says how
to read it; tests/test_soak.py runs a 12 s version.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from wire_robot import Robot, start_daemon, wait_alive  # noqa: E402

from tatic.protocol.net import endpoint, free_port  # noqa: E402

SIM_START_S = 5.0


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


def _sim(ep: str, seed: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "tatic", "sim", "--mode", "realtime",
                             "--connect", ep, "--seed", str(seed), "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def soak(seconds: float, poll_s: float = 2.0, warmup_s: float = 5.0) -> dict[str, Any]:
    ep = endpoint(free_port())
    daemon = start_daemon(ep)
    observer = sim = None
    polls: list[dict[str, Any]] = []
    runs = 0
    try:
        observer = Robot(ep)  # used only to query the status (it publishes nothing)
        wait_alive(observer)
        t0 = time.monotonic()
        sim = _sim(ep, runs)
        started = time.monotonic()
        while time.monotonic() - t0 < seconds:
            time.sleep(poll_s)
            if sim.poll() is not None:  # a scenario finished: the next person, same daemon
                runs += 1
                sim = _sim(ep, runs)
                started = time.monotonic()
            st = observer.status()
            # A sim (re)starting loads MuJoCo for a few seconds: no state is due then.
            due = time.monotonic() - started > SIM_START_S
            polls.append({"t": round(time.monotonic() - t0, 2), "due": due,
                          "rss_mb": rss_mb(daemon.pid),
                          "health": st["health"], "counters": st["counters"],
                          "step_p50_ms": st["step_ms"]["p50"],
                          "step_p99_ms": st["step_ms"]["p99"],
                          "commit_latency_p50_ms": st["commit_latency_ms"]["p50"]})
    finally:
        for p in (sim, daemon):
            if p is not None and p.poll() is None:
                p.terminate()
                p.wait(15)
        if observer is not None:
            observer.z.close()
    c = polls[-1]["counters"]
    # Warm-up counts from the first poll with state due (the first sim loads for a while).
    first_due = next((p["t"] for p in polls if p["due"]), polls[0]["t"])
    after = [p for p in polls if p["t"] >= first_due + warmup_s] or polls
    done = [p["counters"]["processed"] for p in polls]
    stall_s = 0.0
    since = polls[0]["t"]
    for prev, cur, p in zip(done, done[1:], polls[1:], strict=False):
        if cur > prev or not p["due"]:
            since = p["t"]
        stall_s = max(stall_s, p["t"] - since)
    p99 = [p["step_p99_ms"] for p in polls if p["step_p99_ms"] is not None]
    return {
        "seconds": seconds, "sim_runs": runs + 1, "polls": len(polls),
        "rss_mb_start": after[0]["rss_mb"], "rss_mb_end": after[-1]["rss_mb"],
        "rss_growth_mb": round(after[-1]["rss_mb"] - after[0]["rss_mb"], 2),
        "rss_max_mb": max(p["rss_mb"] for p in polls),
        "processed": c["processed"], "dropped": c["queue_drops"] + c["malformed"]
        + c["nonfinite"], "lost": c.get("lost", 0), "gaps": c["gaps"], "late": c["late"],
        "commits": c["commits"],
        "stream_restarts": c["stream_restarts"],
        "step_p99_ms_max": max(p99, default=None),
        "health_failed": any(p["health"] == "failed" for p in polls),
        "longest_stall_s": round(stall_s, 2), "timeline": polls,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--poll-s", type=float, default=5.0)
    ap.add_argument("--json", help="write the full report (with the timeline) here")
    args = ap.parse_args()
    rep = soak(60.0 * args.minutes, poll_s=args.poll_s, warmup_s=30.0)
    if args.json:
        Path(args.json).write_text(json.dumps(rep, indent=1))
    print(json.dumps({k: v for k, v in rep.items() if k != "timeline"}, indent=1))
    return 1 if rep["health_failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
