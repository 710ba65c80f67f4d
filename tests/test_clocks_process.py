"""The robot's clock against a real `tatic daemon` process over loopback Zenoh (lockstep
records from a robot on the wire): the behaviours `tests/test_clocks.py` checks on the
daemon's worker in-process, here through the network, the daemon's own threads, its status
and the commands it publishes. Documented in docs/reliability.md ("Clocks")."""

from __future__ import annotations

import time

import pytest
from wire_robot import Robot, wired_daemon


@pytest.fixture
def wired():
    with wired_daemon() as (robot, _):
        yield robot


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
    assert wired.wait(lambda c: c["kind"] == "resume", timeout=5.0) is not None
    st = wired.status()["counters"]
    assert st["gaps"] == 1 and st["stream_restarts"] == 0
    assert [c["kind"] for c in _holds(wired)] == ["hold", "resume"]


def _settled(robot: Robot, pred, timeout: float = 10.0) -> dict:
    """The status counters once `pred` holds on them: after a restart the robot's ack wait can
    be met by an ack of the old stream, so the daemon may still be processing."""
    deadline = time.monotonic() + timeout
    while True:
        st = robot.status()["counters"]
        if pred(st) or time.monotonic() > deadline:
            return st
        time.sleep(0.05)


def test_a_restarted_robot_clock_is_a_new_stream_held_until_fresh(wired: Robot) -> None:
    _feed(wired, 30)
    wired.seq, wired.t = 0, 0.0  # a restarted robot: seq and clock from 0
    _feed(wired, 5)
    st = _settled(wired, lambda c: c["processed"] >= 30 * 20 + 5 * 20 - 19)
    assert st["stream_restarts"] == 1 and st["gaps"] == 0
    assert wired.wait(lambda c: c["kind"] == "resume", timeout=5.0) is not None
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
