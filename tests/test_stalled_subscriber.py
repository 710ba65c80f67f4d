"""A stalled subscriber does not stall the 1 kHz path (issue 15).

A subscriber whose callback never returns stops reading its link (tests/stalled_subscriber.py,
with a 4 kB receive buffer), so whatever is sent to it backs up on the sender: the daemon
(peer to peer, the default deployment) or the cell's router (client mode). Meanwhile a wire
robot publishes state at the nominal 1 kHz (one record a message, `tatic sim`'s real-time
form), paced by wall clock, for a few seconds. Pressure on the stalled link:
- peer: the stalled peer subscribes to everything the daemon publishes and floods it with
  status queries whose replies it never reads (about 2000 a second, ~1.5 kB each);
- router: the stalled client subscribes to `tatic/**` (the robot's state included) while a
  third session puts 64 kB messages on a key only it subscribes to (~50 MB offered).

Properties, not speeds (the machine is shared): every record sent is received and processed,
none shed (`queue_drops` 0), the worker never stops (acknowledgements advance between every
two status polls), health is never `failed`, and every command stays well-formed. Late
samples and stale holds are load on this machine, not the stall (the same runs with a reader
instead of the stalled subscriber show as many): reported, not asserted.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh
from wire_robot import Robot, wait_alive

from tatic.protocol import wire
from tatic.protocol.net import endpoint, free_port, open_session
from tatic.sim.robot.scenario import load_scenario

SECONDS = 5.0
RATE = 1000  # records (= messages) a second: the nominal rate
STALLED = Path(__file__).parent / "stalled_subscriber.py"


def _daemon(ep: str, mode: str, tmp_path: Path) -> subprocess.Popen:
    args = ["--listen", ep] if mode == "peer" else ["--connect", ep]
    if mode == "client":
        cfg = tmp_path / "client.toml"
        cfg.write_text('[network]\nmode = "client"\n')
        args += ["--config", str(cfg)]
    p = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--engine", "rule", *args],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    first = p.stdout.readline()
    assert "tatic daemon" in first and "error" not in first, first
    return p


@pytest.mark.parametrize("topology", ["peer", "router"])
def test_a_stalled_subscriber_does_not_stall_the_1khz_path(tmp_path: Path,
                                                          topology: str) -> None:
    ep = endpoint(free_port())
    procs: list[subprocess.Popen] = []
    sessions: list[zenoh.Session] = []
    robot = None
    try:
        mode = "peer"
        if topology == "router":
            router = subprocess.Popen([sys.executable, "-m", "tatic.daemon.router", "--listen",
                                       ep], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      text=True)
            procs.append(router)
            assert "listening" in router.stdout.readline()
            mode = "client"
        daemon = _daemon(ep, mode, tmp_path)
        procs.append(daemon)
        robot = Robot(ep, mode=mode)
        wait_alive(robot)
        robot.z.put(f"{robot.prefix}/task", json.dumps(load_scenario().task_message()))
        robot.send(robot.records(40))  # lockstep: acknowledged, the task planned
        extra = [f"{robot.prefix}/status"] if topology == "peer" else []
        stalled = subprocess.Popen([sys.executable, str(STALLED), mode, ep, "tatic/**", *extra],
                                   stdout=subprocess.PIPE, text=True)
        procs.append(stalled)
        assert stalled.stdout.readline().strip() == "ready"
        acked = [0]
        bad: list[bytes] = []

        def on_cmd(sample: zenoh.Sample) -> None:
            raw = sample.payload.to_bytes()
            msg = wire.parse_command(raw)
            if msg is None:
                bad.append(raw)
            elif msg["kind"] == "heartbeat" and "ack" in msg:
                acked[0] = max(acked[0], int(msg["ack"]))

        sub = robot.z.declare_subscriber(f"{robot.prefix}/command", on_cmd)
        pre = robot.status()["counters"]
        robot.z.put(f"{robot.prefix}/state", wire.encode_state(robot.records(1, flags=0)))
        assert stalled.stdout.readline().strip() == "stalled"  # its callback never returns
        # The baseline once the daemon has processed that one record too (else it may land
        # inside the measured window and be counted as one of the flood's).
        deadline = time.monotonic() + 10
        while True:
            c0 = robot.status()["counters"]
            if c0["processed"] >= pre["processed"] + 1:
                break
            assert time.monotonic() < deadline, (pre, c0)
            time.sleep(0.05)
        first_seq = robot.seq
        # The flood comes from a session of its own (its own link to the router): the
        # robot's link carries only its state.
        flooder = open_session(connect=[ep], mode=mode)
        sessions.append(flooder)
        flood = flooder.declare_publisher(f"{robot.prefix}/junk")
        blob = bytes(64 * 1024)
        offered = 0
        done = threading.Event()
        sent = [0]

        def publish() -> None:
            t0 = time.monotonic()
            while time.monotonic() - t0 < SECONDS:
                recs = robot.records(10, flags=0)
                for i in range(10):
                    robot.pub.put(wire.encode_state(recs[i:i + 1]))
                sent[0] += 10
                time.sleep(max(0.0, t0 + sent[0] / RATE - time.monotonic()))
            done.set()

        th = threading.Thread(target=publish, daemon=True)
        th.start()
        polls = []
        while not done.wait(0.7):
            if topology == "router" and offered < 50e6:
                for _ in range(100):
                    flood.put(blob)
                    offered += len(blob)
            st = robot.status()
            polls.append((acked[0], st))
            assert st["health"] != "failed" and daemon.poll() is None, st
        th.join()
        # Drain: everything sent has been processed once the counters stop moving.
        deadline = time.monotonic() + 20
        last = robot.seq - 1
        while acked[0] < last:
            assert time.monotonic() < deadline, (acked[0], last)
            time.sleep(0.1)
        st = robot.status()
        c = {k: v - c0.get(k, 0) for k, v in st["counters"].items()}
        print(f"{topology}: sent {sent[0]} records at {RATE}/s with a stalled subscriber "
              f"({offered / 1e6:.0f} MB flooded toward it); received {c['received']}, "
              f"processed {c['processed']}, shed {c['queue_drops']}, lost {c['lost']}, "
              f"gaps {c['gaps']}, "
              f"late {c['late']}, stale holds {c['stale_holds']}, step_ms {st['step_ms']}")
        assert stalled.poll() is None  # still there, still stalled
        assert robot.seq - first_seq == sent[0]
        assert c["received"] == c["processed"] == sent[0]
        assert c["queue_drops"] == c["malformed"] == c["gaps"] == c["lost"] == 0
        # The worker never stopped: every poll window saw acknowledgements advance.
        acks = [a for a, _ in polls]
        assert len(acks) >= 3 and all(b > a for a, b in zip(acks, acks[1:], strict=False))
        assert not bad
        sub.undeclare()
    finally:
        for z in sessions:
            z.close()
        if robot is not None:
            robot.z.close()
        for p in reversed(procs):
            p.kill()
            p.wait()
