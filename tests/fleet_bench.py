"""A cell through one router at 1 kHz: a bounded benchmark (not a CI test; issue 15's fleet).

    python tests/fleet_bench.py --recording DIR/demo.mcap [--robots 4] [--seconds 60]
                                [--json fleet.json]

One Zenoh router (`python -m tatic.daemon.router`), N `tatic daemon`s (`--robot armK`, rule
engine, client mode) and one light replay process that plays a recorded state stream (the
`tatic/arm0/state` messages of a `tatic demo` recording; make one with `tatic demo --out DIR`)
to every `tatic/armK/state` at the nominal 1 kHz, paced by the wall clock, one record a
message as `tatic sim` sends in real time; behind the clock (descheduled), what is due goes
out together, up to 20 records a message, as `tatic sim` does (`--single`: never). The
recording's task goes to each prefix first. Past the recording's end it plays again with seq
and stamps shifted on, so each daemon sees one continuous stream.

Reported per robot: records sent, received, processed, shed (`queue_drops`), gaps, late,
stale holds, semantic-step p99 and the daemon's CPU (share of one core, from /proc); the
router's and the replayer's CPU; the machine's busy share of all its cores and its load.
Target (issue 15): 0 drops. Everything on loopback (127.0.0.1, multicast scouting off).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

TICK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK  # utime + stime


def _machine() -> tuple[float, float]:
    """(busy, total) jiffies of all cores (/proc/stat)."""
    v = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    idle = v[3] + v[4]
    return float(sum(v) - idle), float(sum(v))


REPLAY = r'''
import json, sys, time
import numpy as np
from tatic.protocol import wire
from tatic.protocol.net import open_session
from tatic.record.importer import read_states
from tatic.record.mcap_file import read
import zenoh
path, ep, n, seconds = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
cc = zenoh.CongestionControl.BLOCK if sys.argv[5] == "block" else zenoh.CongestionControl.DROP
batch = sys.argv[6] == "batch"
rec = read_states(path, "tatic/arm0").rec.copy()
rec["flags"] &= ~np.uint32(wire.FLAG_LOCKSTEP)  # real-time form: one record a message
task = next(m.data for m in read(path, ["tatic/arm0/task"]))
z = open_session(connect=[ep], mode="client")
pubs = [z.declare_publisher(f"tatic/arm{k}/state", congestion_control=cc) for k in range(n)]
for k in range(n):
    z.put(f"tatic/arm{k}/task", task)
time.sleep(1.0)
print("replaying", flush=True)
span_seq = int(rec["seq"][-1]) - int(rec["seq"][0]) + 1
span_t = float(rec["stamp"][-1] - rec["stamp"][0]) + 1e-3
sent, i, loop = 0, 0, 0
t0 = time.monotonic()
while time.monotonic() - t0 < seconds:
    # One record a message while on time; behind the clock, what is due goes out together
    # (up to 20, one semantic step), as tatic sim does.
    due = int((time.monotonic() - t0) * 1000.0) - sent
    if due <= 0:
        time.sleep(max(0.0, t0 + (sent + 1) / 1000.0 - time.monotonic()))
        continue
    m = min(due, 20, len(rec) - i) if batch else 1
    r = rec[i:i + m].copy()
    r["seq"] += loop * span_seq
    r["stamp"] += loop * span_t
    data = wire.encode_state(r)
    for p in pubs:
        p.put(data)
    i += m
    sent += m
    if i == len(rec):
        i, loop = 0, loop + 1
print(json.dumps({"sent": sent, "wall_s": time.monotonic() - t0}), flush=True)
time.sleep(2.0)
'''


def _status(z: Any, prefix: str) -> dict[str, Any]:
    for r in z.get(f"{prefix}/status", timeout=5.0):
        if r.ok is not None:
            return json.loads(r.ok.payload.to_bytes())
    return {}


def main(argv: list[str] | None = None) -> int:
    from tatic.protocol.net import endpoint, free_port, open_session

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recording", required=True, help="a tatic demo / tatic record .mcap")
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--json", help="write the report here")
    ap.add_argument("--single", action="store_true",
                    help="always one record a message, even when behind the clock (a burst "
                         "of puts on catching up)")
    ap.add_argument("--block", action="store_true",
                    help="the replayer's publishers block on congestion instead of dropping "
                         "(Zenoh's default, and tatic sim's, is to drop): tells loss at the "
                         "source from loss further on")
    a = ap.parse_args(argv)
    ep = endpoint(free_port())
    tmp = Path(tempfile.mkdtemp(prefix="tatic-fleet-"))
    (tmp / "client.toml").write_text('[network]\nmode = "client"\n')
    procs: list[subprocess.Popen] = []
    try:
        router = subprocess.Popen([sys.executable, "-m", "tatic.daemon.router", "--listen", ep],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        procs.append(router)
        assert "listening" in router.stdout.readline()
        daemons = []
        for k in range(a.robots):
            p = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--connect", ep,
                                  "--robot", f"arm{k}", "--engine", "rule", "--config",
                                  str(tmp / "client.toml")], stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True)
            procs.append(p)
            daemons.append(p)
        for p in daemons:
            line = p.stdout.readline()
            assert "tatic daemon" in line and "error" not in line, line
        z = open_session(connect=[ep], mode="client")
        rep = subprocess.Popen([sys.executable, "-c", REPLAY, a.recording, ep, str(a.robots),
                                str(a.seconds), "block" if a.block else "drop",
                                "single" if a.single else "batch"],
                               stdout=subprocess.PIPE, text=True)
        procs.append(rep)
        assert rep.stdout.readline().strip() == "replaying"
        # Counters from zero: nothing but the task reached a daemon before the replay.
        c0: list[dict[str, int]] = [{} for _ in range(a.robots)]
        cpu0 = {p.pid: _cpu_s(p.pid) for p in procs}
        m0, w0 = _machine(), time.monotonic()
        load = []
        while rep.poll() is None:
            line = rep.stdout.readline()
            if line.startswith("{"):
                sent = json.loads(line)
                break
            load.append(os.getloadavg()[0])
        wall = time.monotonic() - w0
        cpu = {p.pid: (_cpu_s(p.pid) - cpu0[p.pid]) / wall for p in procs}
        m1 = _machine()
        time.sleep(1.5)  # the last records drain
        robots = []
        for k, p in enumerate(daemons):
            st = _status(z, f"tatic/arm{k}")
            c = {key: v - c0[k].get(key, 0) for key, v in st["counters"].items()}
            robots.append({"robot": f"arm{k}", "sent": sent["sent"], **{
                key: c[key] for key in ("received", "processed", "queue_drops", "lost", "gaps",
                                        "late", "stale_holds", "malformed")},
                "step_ms_p99": st["step_ms"]["p99"], "cpu_core_share": round(cpu[p.pid], 3)})
        z.close()
        ncpu = os.cpu_count() or 1
        report = {
            "robots": robots, "seconds": a.seconds, "rate_hz": 1000,
            "router_cpu_core_share": round(cpu[router.pid], 3),
            "replayer_cpu_core_share": round(cpu[rep.pid], 3),
            "machine": {"cores": ncpu,
                        "busy_share_all_cores": round((m1[0] - m0[0]) / (m1[1] - m0[1]), 3),
                        "loadavg_1min_max": max(load, default=os.getloadavg()[0])},
            "recording": a.recording, "wall_s": round(wall, 1),
            "publisher_congestion_control": "block" if a.block else "drop",
            "catch_up": "single" if a.single else "batch",
        }
        for r in robots:
            print(f"{r['robot']}: sent {r['sent']} received {r['received']} processed "
                  f"{r['processed']} shed {r['queue_drops']} lost {r['lost']} gaps {r['gaps']} "
                  f"late {r['late']} "
                  f"stale holds {r['stale_holds']} step p99 {r['step_ms_p99']:.1f} ms "
                  f"cpu {100 * r['cpu_core_share']:.0f} % of a core")
        print(f"router cpu {100 * report['router_cpu_core_share']:.0f} %, replayer "
              f"{100 * report['replayer_cpu_core_share']:.0f} % of a core; machine "
              f"{100 * report['machine']['busy_share_all_cores']:.0f} % busy of {ncpu} cores")
        if a.json:
            Path(a.json).write_text(json.dumps(report, indent=1))
        return 0 if all(r["queue_drops"] == r["lost"] == 0 and r["received"] == r["sent"]
                        for r in robots) else 1
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


if __name__ == "__main__":
    sys.exit(main())
