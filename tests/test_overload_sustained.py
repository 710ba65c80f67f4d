"""Sustained overload (bounded, a few seconds each): state at 2x and then 5x the nominal rate
(1 kHz, one record per message, as `tatic sim` in real time), paced, then 2 s as fast as one
Python publisher can (5 records per message, far beyond what the daemon processes), over
loopback Zenoh, into one `tatic daemon` with a task running. The policy under test
(docs/reliability.md, Overload): the callback never blocks; the queue holds `queue_size`
messages and sheds what does not fit, counted `queue_drops`; the worker goes on processing;
a hole in what is processed is a gap (hold until fresh). Checked as properties, never as speeds:
- accounting: every message sent was either received or shed and counted, and everything
  received was processed (or counted duplicate / out of order);
- the worker never stops: `processed` grows in every status poll window;
- health never `failed`, the process stays up;
- the lag (records sent but not yet acknowledged by the daemon's heartbeats) stays bounded by
  what the queue can hold plus one second of input: shedding, not an ever-growing backlog;
- every command is well-formed and in bounds (speed scale in [0, 1], waypoints within reach).
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import zenoh
from wire_robot import Robot, start_daemon, wait_alive

from tatic.protocol import wire
from tatic.protocol.net import endpoint, free_port
from tatic.sim.robot.scenario import load_scenario

QUEUE = 256  # messages: small, so that sustained overload overflows it within seconds
# (x nominal or None: as fast as possible, seconds, records per message)
PHASES = ((2, 3.0, 1), (5, 3.0, 1), (None, 2.0, 5))
REACH = 1.2  # m from the base: beyond any Panda waypoint (reach 0.855 m)


class Acks:
    """The daemon's heartbeats: the last acknowledged seq, and the worst lag seen."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.sent = 0  # the last seq put (written by the publisher thread)
        self.max_lag = 0
        self.lock = threading.Lock()
        self.sub = robot.z.declare_subscriber(f"{robot.prefix}/command", self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        msg = wire.parse_command(sample.payload.to_bytes())
        if msg is not None and msg["kind"] == "heartbeat" and "ack" in msg:
            with self.lock:
                self.max_lag = max(self.max_lag, self.sent - int(msg["ack"]))


def _publish(robot: Robot, acks: Acks, rate: int | None, seconds: float, per: int) -> int:
    """`rate` messages of `per` records a second (None: unpaced) for `seconds`, paced in
    10 ms chunks. The publisher blocks on congestion rather than drop: every message reaches
    the daemon's callback. Returns the records sent."""
    chunk = 20 if rate is None else rate // 100
    n = 0
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        recs = robot.records(chunk * per, flags=0)
        for i in range(chunk):
            robot.pub.put(wire.encode_state(recs[i * per:(i + 1) * per]))
        n += chunk
        with acks.lock:
            acks.sent = int(recs["seq"][-1])
        if rate is not None:
            time.sleep(max(0.0, t0 + n / rate - time.monotonic()))
    return n * per


def _settled(robot: Robot) -> dict:
    """The counters once nothing more arrives (received + shed stop moving)."""
    deadline = time.monotonic() + 20
    prev, c = None, robot.status()["counters"]
    while prev is None or (c["received"], c["queue_drops"]) != prev:
        assert time.monotonic() < deadline, c
        prev = (c["received"], c["queue_drops"])
        time.sleep(0.3)
        c = robot.status()["counters"]
    return c


def test_sustained_2x_and_5x_are_shed_counted_and_survived(tmp_path) -> None:
    cfg = tmp_path / "overload.toml"
    cfg.write_text(f"[service]\nqueue_size = {QUEUE}\n")
    ep = endpoint(free_port())
    proc = start_daemon(ep, "--config", str(cfg))
    robot = None
    try:
        robot = Robot(ep)
        robot.pub = robot.z.declare_publisher(f"{robot.prefix}/state",
                                              congestion_control=zenoh.CongestionControl.BLOCK)
        acks = Acks(robot)
        wait_alive(robot)
        robot.z.put(f"{robot.prefix}/task", json.dumps(load_scenario().task_message()))
        robot.send(robot.records(40))  # lockstep: a baseline, acknowledged (plans the task)
        base = robot.status()["counters"]
        sent = shed = 0  # records
        polls: list[dict] = []
        lags: list[tuple[int, float, int]] = []  # per phase: max lag, records/s, per
        for mult, seconds, per in PHASES:
            done = threading.Event()
            box: dict[str, int] = {}
            rate = None if mult is None else 1000 * mult

            def pub(rate: int | None = rate, seconds: float = seconds, per: int = per,
                    done: threading.Event = done, box: dict = box) -> None:
                box["n"] = _publish(robot, acks, rate, seconds, per)
                done.set()

            c0 = robot.status()["counters"]
            with acks.lock:
                acks.max_lag = 0
            th = threading.Thread(target=pub, daemon=True)
            th.start()
            while not done.wait(0.7):
                st = robot.status()
                polls.append(st)
                assert st["health"] != "failed" and proc.poll() is None, st
            th.join()
            c1 = _settled(robot)  # every message of this phase arrived or was shed
            shed += (c1["queue_drops"] - c0["queue_drops"]) * per
            sent += box["n"]
            lags.append((acks.max_lag, box["n"] / seconds, per))
            print(f"{mult or 'max'}x: {box['n']} records in {seconds} s ({per} a message): "
                  f"shed {(c1['queue_drops'] - c0['queue_drops']) * per} records, "
                  f"max lag {acks.max_lag} records")
        # Drain: the counters stop moving.
        deadline = time.monotonic() + 20
        prev, st = None, robot.status()
        while prev is None or st["counters"]["processed"] != prev["counters"]["processed"]:
            assert time.monotonic() < deadline, st["counters"]
            time.sleep(0.5)
            prev, st = st, robot.status()
        c = {k: v - base.get(k, 0) for k, v in st["counters"].items()}
        print(f"sent {sent}; received {c['received']}, shed {c['queue_drops']} "
              f"(queue {QUEUE}), processed {c['processed']}, gaps {c['gaps']}, "
              f"late {c['late']}, step_ms {st['step_ms']}")
        assert st["health"] != "failed" and proc.poll() is None
        # Accounting: each message was received or shed, and counted either way.
        assert c["received"] + shed == sent
        assert c["processed"] == c["received"] - c["duplicate"] - c["out_of_order"]
        assert c["malformed"] == c["nonfinite"] == 0
        # The worker never stopped: processed grew between every two polls under load.
        done_counts = [p["counters"]["processed"] for p in polls]
        assert len(done_counts) >= 6 and all(b > a for a, b in zip(done_counts, done_counts[1:],
                                                                   strict=False)), done_counts
        # Bounded: the backlog (sent, not yet acknowledged) never exceeded what the queue
        # holds plus what one heartbeat period and Zenoh's buffers can carry. That carry is
        # time, so the bound is 1 s of input (a full test run on 2 shared cores once lagged
        # 0.58 s in the 2 s unpaced phase); a worker that stalled would lag the whole phase.
        for lag, rate, per in lags:
            assert lag <= QUEUE * per + 1.0 * rate, lags
        # Shed, not hidden: past its capacity the queue overflows, counted as queue_drops,
        # and the holes that leaves in the stream are gaps (each one a hold until fresh).
        assert c["queue_drops"] > 0 and c["gaps"] > 0, c
        # Commands: well-formed and in bounds.
        kinds = set()
        for cmd in robot.cmds:
            msg = wire.parse_command(wire.dumps(cmd))
            assert msg is not None, cmd
            kinds.add(msg["kind"])
            if msg["kind"] == "speed":
                assert 0.0 <= msg["scale"] <= 1.0, msg
            if msg["kind"] == "path":
                p = np.asarray(msg["p"])
                assert np.linalg.norm(p, axis=1).max() < REACH and p[:, 2].min() > -0.05, msg
        assert "path" in kinds, kinds  # the task ran: there were paths to check
        # And right after, it serves normally: lockstep records acknowledged.
        robot.send(robot.records(20))
    finally:
        if robot is not None:
            robot.z.close()
        proc.terminate()
        proc.wait(timeout=15)
