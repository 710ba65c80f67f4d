"""The robot's clock, as the daemon sees it (in-process worker path, lockstep records).

Documented behaviour (docs/reliability.md): only the robot's own stamps order and time the
stream; the daemon's wall clock is used only for its stale-state timer and the `late` count, so
an offset or a drift between the two clocks changes nothing. A jump forward beyond stale_ms is
a gap: the estimator restarts, and the daemon holds until a semantic step of fresh data arrives.
A jump back (a restarted robot, counting seq and its clock from 0, or a clock stepped back) is
adopted as a new stream after one semantic step of records that continue each other. It then
restarts the estimator and holds the same way. A stray or replayed old record is only counted
out of order.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from wire_robot import Q0, Robot

from tatic.protocol import wire


@pytest.fixture
def rig():
    import tatic_core as tc
    from tatic import models
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon
    from tatic.planner import Task
    from tatic.sim.robot.scenario import load_scenario

    d = Daemon(load_config(None, {"service": {"engine": "rule"}}))
    d.task = Task.from_json(load_scenario().task_message())
    sent: list[dict] = []
    d.send = lambda body: sent.append(dict(body))  # type: ignore[method-assign]
    r = Robot.__new__(Robot)  # its record builder only
    r.seq, r.t = 0, 0.0
    r.tau0 = tc.Robot.from_urdf(models.urdf_path("panda")).gravity_torque(Q0)
    return d, sent, r


def _feed(d, r, steps: int, per: int = 20) -> None:
    for _ in range(steps):
        d._message(0.0, wire.encode_state(r.records(per)))


def _kinds(sent: list[dict]) -> list[str]:
    return [c["kind"] for c in sent if c["kind"] in ("hold", "resume")]


def test_a_restarted_robot_is_a_new_stream(rig) -> None:
    d, sent, r = rig
    _feed(d, r, 50)  # 1 s of stream A
    before = dict(d.c.__dict__)
    r.seq, r.t = 0, 0.0  # the robot restarts: seq and clock from 0
    _feed(d, r, 10)
    c = d.c
    assert c.stream_restarts == 1
    assert c.out_of_order - before["out_of_order"] == 19  # until one step confirmed it
    assert c.processed - before["processed"] == 10 * 20 - 20 + 1
    assert _kinds(sent) == ["hold", "resume"]  # held over the restart, until fresh
    assert sent[[x["kind"] for x in sent].index("hold")]["reason"] == "stale"
    assert not d.stale_hold and c.gaps == 0


def test_a_replayed_old_record_never_resets(rig) -> None:
    d, sent, r = rig
    _feed(d, r, 50)
    for seq in (3, 4, 900, 5):  # old records, also a short run of consecutive ones
        old = r.records(1)
        old["seq"], old["stamp"] = seq, 1e-3 * seq
        r.seq -= 1
        r.t -= 1e-3
        d._message(0.0, wire.encode_state(old))
    _feed(d, r, 5)
    assert d.c.stream_restarts == 0 and d.c.out_of_order == 4 and _kinds(sent) == []


def test_a_clock_jump_forward_is_a_gap_and_holds_until_fresh(rig) -> None:
    d, sent, r = rig
    _feed(d, r, 20)
    r.t += 5.0  # the robot's clock steps 5 s forward, seq continues
    _feed(d, r, 3)
    assert d.c.gaps == 1 and d.c.stream_restarts == 0
    assert _kinds(sent) == ["hold", "resume"]


def test_a_clock_stepped_back_is_a_new_stream(rig) -> None:
    d, sent, r = rig
    _feed(d, r, 50)
    r.t -= 10.0  # e.g. a robot clock resynchronised backwards; seq continues
    _feed(d, r, 5)
    assert d.c.stream_restarts == 1 and _kinds(sent) == ["hold", "resume"]


def test_offset_and_drift_between_clocks_change_nothing(rig) -> None:
    """A robot clock 10^6 s ahead and 1 % fast: no drop, gap, hold or late sample."""
    d, sent, r = rig
    r.t = 1e6
    for _ in range(100):
        rec = r.records(20)
        rec["stamp"] = 1e6 + (rec["stamp"] - 1e6) * 1.01
        d._message(time.monotonic(), wire.encode_state(rec))
    c = d.c
    assert c.processed == 2000 and c.gaps == c.out_of_order == c.late == 0
    assert _kinds(sent) == [] and np.isfinite(d.status()["uptime_s"])


def test_records_lost_without_a_gap_are_counted(rig) -> None:
    """A hole in seq shorter than stale_ms holds nothing (no gap) but is counted `lost`, so a
    soak or a fleet run can show "0 samples lost"; duplicates and a restart count nothing."""
    d, sent, r = rig
    _feed(d, r, 5)
    assert d.c.lost == 0
    r.seq += 7
    r.t += 7e-3  # 7 records never arrived (7 ms: no gap)
    _feed(d, r, 5)
    assert d.c.lost == 7 and d.c.gaps == 0 and "hold" not in _kinds(sent)
    one = wire.encode_state(r.records(1))
    d._message(0.0, one)
    d._message(0.0, one)  # the same record again
    assert d.c.duplicate == 1 and d.c.lost == 7
    r.seq, r.t = 0, 0.0  # a restarted robot: a new stream, nothing lost
    _feed(d, r, 5)
    assert d.c.stream_restarts == 1 and d.c.lost == 7
