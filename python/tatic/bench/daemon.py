"""The daemon end to end, two ways, on tatic.bench.stream's synthetic stream (shipped config,
shipped model, the shipped scenario's task):

- `worker`: in process, `Daemon._message` per 20-record state message: decode, the
  per-record checks, the pipeline (estimator, features, segmenter, engine, commit rule), the
  mission and the adaptation layer, exactly the worker thread's path, without Zenoh.
- `roundtrip`: a real `tatic daemon` process on loopback Zenoh, driven in lockstep by a robot
  session here: the time from putting a semantic step's 20 records to receiving the daemon's
  heartbeat that acknowledges the last of them (encode, Zenoh both ways, the worker, and the
  command encoding). Nothing here is a test.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections import deque
from typing import Any

import numpy as np

from tatic.bench.pipeline import WARMUP_STEPS, shipped_daemon
from tatic.bench.record import Bench, Stat
from tatic.errors import TaticError
from tatic.protocol import wire


def worker(cycles: int) -> tuple[list[Bench], Any]:
    """The in-process worker rows, and the task context its mission ended with."""
    from tatic.bench import stream

    d = shipped_daemon()
    rec = stream.records(cycles)
    S = stream.STRIDE
    ns: dict[bool, list[float]] = {False: [], True: []}
    for k in range(rec.shape[0] // S):
        payload = wire.encode_state(rec[k * S:(k + 1) * S])
        t0 = time.perf_counter_ns()
        d._message(time.monotonic(), payload)
        dt = (time.perf_counter_ns() - t0) / 1e3
        if k >= WARMUP_STEPS:
            ns[stream.in_contact(k)].append(dt)
    c = d.c
    if c.processed != rec.shape[0] or d.mission is None:
        raise RuntimeError(f"the in-process daemon did not process the bench stream "
                           f"(processed {c.processed} of {rec.shape[0]}, mission "
                           f"{d.mission is not None}, degraded {d.degraded})")
    p = {"stream_s": 2 * cycles, "engine": d.engine.model_id, "commits": c.commits,
         "semantic_steps": c.semantic_steps}
    rows = [Bench(f"daemon.worker.{w}", f"daemon worker, one 20-record state message in "
                  f"process ({label})", "daemon", "us", Stat.of(ns[push]), params=p)
            for push, w, label in ((False, "free", "at rest"),
                                   (True, "push", "during a 20 N push"))]
    return rows, d.mission.context()


class _Robot:
    """The robot side of the round trip: state out, acknowledgements in."""

    def __init__(self, ep: str, prefix: str) -> None:
        from tatic.protocol.net import open_session

        self.prefix = prefix
        self.z = open_session(connect=[ep])
        self.pub = self.z.declare_publisher(f"{prefix}/state")
        self.ack = -1
        self.paths = 0
        self.cv = threading.Condition()
        self.sub = self.z.declare_subscriber(f"{prefix}/command", self._on)

    def _on(self, sample: Any) -> None:
        try:
            msg = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if not isinstance(msg, dict):
            return
        with self.cv:
            if msg.get("kind") == "heartbeat" and isinstance(msg.get("ack"), int):
                self.ack = max(self.ack, msg["ack"])
            elif msg.get("kind") == "path":
                self.paths += 1
            self.cv.notify_all()

    def alive(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if list(self.z.liveliness().get(f"{self.prefix}/alive/daemon")):
                return True
            time.sleep(0.05)
        return False

    def wait_ack(self, seq: int, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        with self.cv:
            while self.ack < seq:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.cv.wait(left)
        return True

    def status(self) -> dict[str, Any] | None:
        for r in self.z.get(f"{self.prefix}/status", timeout=5.0):
            if r.ok is not None:
                st: dict[str, Any] = json.loads(r.ok.payload.to_bytes())
                return st
        return None


def roundtrip(cycles: int, timeout_s: float = 30.0) -> list[Bench]:
    """The lockstep round trip through a `tatic daemon` process (loopback, a free port)."""
    from tatic.bench import stream
    from tatic.protocol.net import endpoint, free_port

    prefix = "tatic/arm0"
    ep = endpoint(free_port())
    proc = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--listen", ep],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    tail: deque[str] = deque(maxlen=20)

    def drain() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            tail.append(line.rstrip())

    robot = None
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        tail.append(first.rstrip())
        threading.Thread(target=drain, daemon=True).start()
        if "tatic daemon" not in first:
            raise TaticError("the daemon for the round-trip bench did not start: "
                             + " | ".join(tail))
        robot = _Robot(ep, prefix)
        if not robot.alive(timeout_s):
            raise TaticError("the daemon's liveliness token never appeared: " + " | ".join(tail))
        robot.z.put(f"{prefix}/task", json.dumps(stream.task_message()))
        deadline = time.monotonic() + timeout_s
        while not (robot.status() or {}).get("task"):  # held before the first state
            if time.monotonic() > deadline:
                raise TaticError("the daemon never took the bench's task: " + " | ".join(tail))
            time.sleep(0.02)
        rec = stream.records(cycles)
        S = stream.STRIDE
        ms: dict[bool, list[float]] = {False: [], True: []}
        for k in range(rec.shape[0] // S):
            chunk = rec[k * S:(k + 1) * S]
            payload = wire.encode_state(chunk)
            t0 = time.perf_counter_ns()
            robot.pub.put(payload)
            if not robot.wait_ack(int(chunk["seq"][-1]), timeout_s):
                raise TaticError(f"no acknowledgement of step {k} from the daemon within "
                                 f"{timeout_s:.0f} s: " + " | ".join(tail))
            dt = (time.perf_counter_ns() - t0) / 1e6
            if k >= WARMUP_STEPS:
                ms[stream.in_contact(k)].append(dt)
        st = robot.status() or {}
    finally:
        if robot is not None:
            robot.z.close()
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    c = st.get("counters", {})
    if c.get("processed") != rec.shape[0] or robot is None or robot.paths < 1:
        raise TaticError(f"the round-trip daemon did not process the whole stream: counters "
                         f"{c}, paths {robot.paths if robot else 0}")
    p = {"stream_s": 2 * cycles, "engine": st.get("model_id"), "commits": c.get("commits"),
         "transport": "zenoh tcp loopback, lockstep"}
    return [Bench(f"daemon.roundtrip.{w}", f"daemon end to end over Zenoh: 20 records put -> "
                  f"acknowledgement received, lockstep ({label})", "daemon", "ms",
                  Stat.of(np.asarray(ms[push])), params=p)
            for push, w, label in ((False, "free", "at rest"),
                                   (True, "push", "during a 20 N push"))]
