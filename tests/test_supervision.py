"""The daemon watches its own threads: a worker that dies or stalls holds the robot, reports
`failed` in its status and exits non-zero (EXIT_FAILED) so that a supervisor restarts it;
never a live-looking daemon that does not process. Real `tatic daemon` processes on loopback
(lockstep flag), with a fault injected into the worker's semantic step."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from wire_robot import PREFIX, Robot, wait_alive

from tatic.daemon.service import EXIT_FAILED
from tatic.protocol.net import endpoint, free_port
from tatic.sim.robot.scenario import load_scenario

# Runs the real daemon CLI with its semantic step replaced by one that fails at step AT.
FAULTY = """
import sys, time
from tatic.daemon import service
from tatic.daemon.cli import daemon_main
calls = [0]
real = service.Daemon._semantic
def faulty(self, *a):
    calls[0] += 1
    if calls[0] == {at}:
        {action}
    return real(self, *a)
service.Daemon._semantic = faulty
sys.exit(daemon_main(sys.argv[1:]))
"""

ACTIONS = {"raises": "raise RuntimeError('injected fault')", "stalls": "time.sleep(120)"}


def _status(robot: Robot) -> dict | None:
    for r in robot.z.get(f"{PREFIX}/status", timeout=3.0):
        if r.ok is not None:
            return json.loads(r.ok.payload.to_bytes())
    return None


@pytest.mark.parametrize("fault", sorted(ACTIONS))
def test_a_failed_worker_holds_reports_and_exits(fault: str, tmp_path: Path) -> None:
    cfg = tmp_path / "daemon.toml"
    cfg.write_text("[service]\nworker_stall_s = 0.5\n")
    ep = endpoint(free_port())
    script = FAULTY.format(at=4, action=ACTIONS[fault])
    proc = subprocess.Popen([sys.executable, "-c", script, "--listen", ep, "--engine", "rule",
                             "--config", str(cfg)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    robot = None
    try:
        assert "tatic daemon" in proc.stdout.readline()
        robot = Robot(ep)
        wait_alive(robot)
        deadline = time.monotonic() + 20
        while not (_status(robot) or {}).get("task"):
            robot.z.put(f"{PREFIX}/task", json.dumps(load_scenario().task_message()))
            assert time.monotonic() < deadline, "the daemon never took the task"
            time.sleep(0.1)
        for _ in range(3):  # three semantic steps processed and acknowledged
            robot.send(robot.records(20))
        assert robot.wait(lambda c: c["kind"] == "path", timeout=5) is not None
        n_cmds = len(robot.cmds)
        robot.send(robot.records(20), ack=False)  # the fourth fails
        hold = robot.wait(lambda c: c["kind"] == "hold" and robot.cmds.index(c) >= n_cmds,
                          timeout=10)
        assert hold is not None and hold["reason"] == "daemon failure"
        st = _status(robot)  # during the grace before exit: it says so
        assert st is not None and st["health"] == "failed" and st["hold"] is True
        assert any(("stalled" if fault == "stalls" else "injected fault") in d
                   for d in st["degraded"])
        code = proc.wait(timeout=20)
    finally:
        if robot is not None:
            robot.z.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == EXIT_FAILED
    err = proc.stderr.read()
    assert ("worker thread stalled" if fault == "stalls" else
            "worker thread failed: RuntimeError: injected fault") in err
    assert "robot told to hold" in err


def test_supervise_returns_zero_on_a_clean_stop() -> None:
    """The same supervisor, no fault: `done` set -> exit 0, no hold sent."""
    import threading

    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon

    d = Daemon(load_config(None, {"service": {"engine": "rule"},
                                  "network": {"listen": [endpoint(free_port())]}}))
    d.start()
    sent: list[dict] = []
    real_send = d.send
    d.send = lambda body: (sent.append(dict(body)), real_send(body))  # type: ignore[method-assign]
    done = threading.Event()
    threading.Timer(0.5, done.set).start()
    assert d.supervise(done) == 0
    assert d.failure is None and not any(c["kind"] == "hold" for c in sent)
