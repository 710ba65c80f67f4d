"""The robot's clock against a real `tatic daemon` process over loopback Zenoh (lockstep
records from a robot on the wire): the behaviours `tests/test_clocks.py` checks on the
daemon's worker in-process, here through the network, the daemon's own threads, its status
and the commands it publishes. Documented in docs/reliability.md ("Clocks")."""

from __future__ import annotations

import json
import time

import pytest
from wire_robot import PREFIX, Robot, start_daemon, wait_alive

from tatic.protocol.net import endpoint, free_port
from tatic.sim.robot.scenario import load_scenario


@pytest.fixture
def wired():
    ep = endpoint(free_port())
    proc = start_daemon(ep)
    robot = None
    try:
        robot = Robot(ep)
        wait_alive(robot)
        robot.z.put(f"{PREFIX}/task", json.dumps(load_scenario().task_message()))
        time.sleep(0.3)
        yield robot
    finally:
        if robot is not None:
            robot.z.close()
        proc.terminate()
        proc.wait(15)


def _feed(robot: Robot, steps: int) -> None:
    for _ in range(steps):
        robot.send(robot.records(20))  # waits for the daemon's ack of each block


def _holds(robot: Robot) -> list[dict]:
    with robot.cv:
        return [c for c in robot.cmds if c["kind"] in ("hold", "resume")]


def test_a_clock_jump_forward_holds_until_fresh_data(wired: Robot) -> None:
    _feed(wired, 20)
    assert _holds(wired) == []
    wired.t += 5.0  # the robot's clock steps 5 s forward; seq continues
    _feed(wired, 3)
    st = wired.status()["counters"]
    assert st["gaps"] == 1 and st["stream_restarts"] == 0
    assert [c["kind"] for c in _holds(wired)] == ["hold", "resume"]


def test_a_restarted_robot_clock_is_a_new_stream_held_until_fresh(wired: Robot) -> None:
    _feed(wired, 30)
    wired.seq, wired.t = 0, 0.0  # a restarted robot: seq and clock from 0
    _feed(wired, 5)
    st = wired.status()["counters"]
    assert st["stream_restarts"] == 1 and st["gaps"] == 0
    kinds = _holds(wired)
    assert [c["kind"] for c in kinds] == ["hold", "resume"]
    assert kinds[0]["reason"] == "stale"


def test_a_robot_clock_far_ahead_and_fast_changes_nothing(wired: Robot) -> None:
    """10^6 s ahead of the daemon's clock and 1 % fast: nothing dropped, no gap, no hold."""
    wired.t = 1e6
    for _ in range(60):
        rec = wired.records(20)
        rec["stamp"] = 1e6 + (rec["stamp"] - 1e6) * 1.01
        wired.send(rec)
    st = wired.status()["counters"]
    assert st["processed"] == 1200
    assert st["gaps"] == st["out_of_order"] == st["stream_restarts"] == 0
    assert _holds(wired) == []
