"""A minimal robot on the wire for daemon tests: state records out, commands and intent in,
all over a real Zenoh session on loopback."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import numpy as np

from tatic.protocol import wire
from tatic.protocol.net import open_session
from tatic.protocol.wire import FLAG_LOCKSTEP

PREFIX = "tatic/arm0"
Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


class Robot:
    """A minimal robot on the wire: publishes state records, collects commands and intent
    events."""

    def __init__(self, ep: str, security=None, prefix: str = PREFIX, mode: str = "peer") -> None:
        self.ep = ep
        self.prefix = prefix
        self.z = open_session(connect=[ep], mode=mode) if security is None else \
            open_session(connect=[ep], security=security, mode=mode)
        self.pub = self.z.declare_publisher(f"{self.prefix}/state")
        self.cmds: list[dict] = []
        self.events: list[dict] = []
        self.cv = threading.Condition()
        self.sub = self.z.declare_subscriber(f"{self.prefix}/command", self._on)
        self.isub = self.z.declare_subscriber(f"{self.prefix}/intent", self._on_intent)
        import tatic_core as tc
        from tatic import models

        self.tau0 = tc.Robot.from_urdf(models.urdf_path("panda")).gravity_torque(Q0)
        self.seq = 0
        self.t = 0.0

    def _on(self, sample) -> None:
        raw = sample.payload.to_bytes()
        if wire.parse_command(raw) is None:  # tests put garbage on this key too
            return
        with self.cv:
            self.cmds.append(json.loads(raw))
            self.cv.notify_all()

    def records(self, n: int, flags: int = FLAG_LOCKSTEP) -> np.ndarray:
        rec = wire.empty_states(n)
        rec["seq"] = self.seq + np.arange(n)
        rec["stamp"] = self.t + 1e-3 * np.arange(n)
        rec["flags"] = flags
        rec["q"] = Q0
        rec["tau"] = self.tau0
        rec["x_ref"] = [0.3, -0.4, 0.15]
        rec["p_ee"] = [0.3, -0.4, 0.15]
        rec["quat_ee"] = [0.0, 1.0, 0.0, 0.0]
        self.seq += n
        self.t += 1e-3 * n
        return rec

    def wait(self, pred, timeout: float = 20.0):
        deadline = time.monotonic() + timeout
        with self.cv:
            while True:
                hit = next((c for c in self.cmds if pred(c)), None)
                if hit is not None or time.monotonic() > deadline:
                    return hit
                self.cv.wait(0.05)

    def send(self, rec: np.ndarray, ack: bool = True) -> None:
        self.pub.put(wire.encode_state(rec))
        if ack:
            last = int(rec["seq"][-1])
            got = self.wait(lambda c: c["kind"] == "heartbeat" and c.get("ack", -1) >= last)
            assert got is not None, "no acknowledgement from the daemon"

    def status(self) -> dict:
        for r in self.z.get(f"{self.prefix}/status", timeout=5.0):
            if r.ok is not None:
                return json.loads(r.ok.payload.to_bytes())
        raise AssertionError("no status reply")


    def _on_intent(self, sample) -> None:
        try:
            ev = json.loads(sample.payload.to_bytes())
        except (ValueError, RecursionError):  # garbage a test put on the key
            return
        if isinstance(ev, dict) and ev.get("schema") == wire.INTENT_SCHEMA:
            with self.cv:
                self.events.append(ev)
                self.cv.notify_all()

    def wait_event(self, pred, timeout: float = 20.0):
        deadline = time.monotonic() + timeout
        with self.cv:
            while True:
                hit = next((e for e in self.events if pred(e)), None)
                if hit is not None or time.monotonic() > deadline:
                    return hit
                self.cv.wait(0.05)

    def push_records(self, n: int, force: np.ndarray, link: int = 5,
                     flags: int = FLAG_LOCKSTEP) -> np.ndarray:
        """`n` records at rest with a force `force` (N, world) on link `link` (0-based)."""
        import tatic_core as tc
        from tatic import models

        if not hasattr(self, "_model"):
            self._model = tc.Robot.from_urdf(models.urdf_path("panda"))
        jac = self._model.point_jacobian(Q0, link, [0.0, 0.0, 0.0])
        rec = self.records(n, flags)
        rec["tau"] = self.tau0 - jac.T @ force  # M qdd + h = tau + J^T f at rest
        return rec


def start_daemon(ep: str, *extra: str) -> subprocess.Popen:
    """`tatic daemon` on `ep` with the rule engine, up (first line printed)."""
    proc = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--listen", ep,
                             "--engine", "rule", *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    first = proc.stdout.readline()
    assert "tatic daemon" in first and "error" not in first, first
    return proc


def wait_alive(robot: Robot, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not list(robot.z.liveliness().get(f"{robot.prefix}/alive/daemon")):
        assert time.monotonic() < deadline, "daemon liveliness token never appeared"
        time.sleep(0.1)


def has_task(robot: Robot, timeout: float = 20.0) -> None:
    """Wait until the daemon's status shows the task it was given."""
    deadline = time.monotonic() + timeout
    while not robot.status().get("task"):
        assert time.monotonic() < deadline, "the daemon never took the task"
        time.sleep(0.1)


@contextlib.contextmanager
def wired_daemon(task: bytes | None = None, *extra: str
                 ) -> Iterator[tuple[Robot, subprocess.Popen]]:
    """A `tatic daemon` process (rule engine) on a free loopback port, a Robot on the wire
    connected to it, and the task (default: the shipped scenario's) taken; stopped after."""
    from tatic.protocol.net import endpoint, free_port
    from tatic.sim.robot.scenario import load_scenario

    ep = endpoint(free_port())
    proc = start_daemon(ep, *extra)
    robot = None
    try:
        robot = Robot(ep)
        wait_alive(robot)
        robot.z.put(f"{robot.prefix}/task",
                    task if task is not None else json.dumps(load_scenario().task_message()))
        has_task(robot)
        yield robot, proc
    finally:
        if robot is not None:
            robot.z.close()
        if proc.poll() is None:
            proc.terminate()
            proc.wait(15)
