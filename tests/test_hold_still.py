"""A held arm stands still, whatever paths arrive; a (re)started daemon's first path is a new
segment for the robot, planned from where the hand is.

Found auditing issue 15: with the robot latched in its watchdog hold, the first path of a
restarted daemon (numbered 1 again, the segment the robot was running) was taken as an update
of that segment at its kept progress, and the executor's IK drove the "held" arm 7 cm toward
it at up to 1 m/s. Two guards, each tested here on its own: the robot side (the executor:
held at a standstill, the reference does not move) and the daemon side (a new mission numbers
its segments after the robot's).

Kinematic (the executor on the simulated Panda's model, no physics) and in-process (the
daemon's worker path on lockstep records); the process-level run is in test_faults.py.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from wire_robot import Q0, Robot

from tatic.adapt import AdaptConfig, arc_path
from tatic.protocol import wire
from tatic.sim.config import load_config
from tatic.sim.robot.executor import Executor, ExecutorConfig
from tatic.sim.scene import READY_Q, build_scene

DT = 0.001


@pytest.fixture(scope="module")
def scene():
    return build_scene(load_config())


def _cmd(segment: int, p0: np.ndarray, p1: np.ndarray, quat: np.ndarray) -> dict:
    body = arc_path(segment, p0, p1, quat, 3, AdaptConfig()).to_command()
    msg = wire.parse_command(wire.dumps(wire.command(body.pop("kind"), 0, 0.0, "arm0",
                                                     **body)))
    assert msg is not None
    return msg


def _moving(scene) -> tuple[Executor, np.ndarray, np.ndarray]:
    """An executor part-way along segment 1 toward a goal 30 cm away."""
    ex = Executor(scene, READY_Q, DT, ExecutorConfig())
    x0, r0 = ex.fk(ex.q_ref)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, r0.reshape(-1))
    goal = x0 + np.array([0.25, 0.15, -0.05])
    ex.set_path(_cmd(1, x0, goal, quat))
    for _ in range(1500):
        ex.step()
    assert 0.1 < ex.sigma < 0.9
    return ex, goal, quat


@pytest.mark.parametrize("latch", ["watchdog", "hold"])
@pytest.mark.parametrize("segment", [1, 2])  # the running segment (an update), or a new one
def test_a_held_arm_does_not_move_on_any_path(scene, latch: str, segment: int) -> None:
    ex, goal, quat = _moving(scene)
    setattr(ex, latch, True)
    for _ in range(200):  # the stop ramp (50 ms), then standstill
        ex.step()
    assert ex.holding()
    q_held, x_held = ex.q_ref.copy(), ex.x_ref.copy()
    # A path from where the hand is (a restarted daemon's), then one from far away.
    for p0 in (x_held, x_held + np.array([0.0, -0.2, 0.1])):
        ex.set_path(_cmd(segment, p0, goal, quat))
        for _ in range(300):
            ex.step()
            assert np.array_equal(ex.q_ref, q_held)
            assert not ex.qd_ref.any() and not ex.v_ref.any()
    assert np.array_equal(ex.x_ref, x_held)
    # Released (the watchdog's latch by an explicit resume), the arm goes on.
    setattr(ex, latch, False)
    for _ in range(500):
        ex.step()
    assert np.linalg.norm(ex.x_ref - x_held) > 1e-3


def test_a_new_segment_from_where_the_hand_is_resumes_without_a_jump(scene) -> None:
    ex, goal, quat = _moving(scene)
    ex.watchdog = True
    for _ in range(200):
        ex.step()
    x_held = ex.x_ref.copy()
    ex.set_path(_cmd(ex.segment + 1, x_held, goal, quat))
    ex.watchdog = False
    steps = []
    for _ in range(300):
        x = ex.x_ref.copy()
        ex.step()
        steps.append(float(np.linalg.norm(ex.x_ref - x)))
    # The path starts at rest where the hand stands and the speed ramps up: no tick moves
    # the reference by as much as the IK's cap (1 mm per tick, 1 m/s).
    assert max(steps) < 0.5 * ex.cfg.max_tcp_step
    assert np.linalg.norm(ex.x_ref - x_held) > 1e-3


def _daemon():
    from tatic.daemon.config import load_config as daemon_config
    from tatic.daemon.service import Daemon
    from tatic.planner import Task
    from tatic.sim.robot.scenario import load_scenario

    d = Daemon(daemon_config(None, {"service": {"engine": "rule"}}))
    d.task = Task.from_json(load_scenario().task_message())
    sent: list[dict] = []
    d.send = lambda body: sent.append(dict(body))  # type: ignore[method-assign]
    r = Robot.__new__(Robot)  # its record builder only: no session
    import tatic_core as tc
    from tatic import models

    r.seq, r.t = 0, 0.0
    r._model = tc.Robot.from_urdf(models.urdf_path("panda"))
    r.tau0 = r._model.gravity_torque(Q0)
    return d, sent, r


@pytest.mark.parametrize("robot_segment", [-1, 4])
def test_a_started_daemon_numbers_its_segments_after_the_robots(robot_segment: int) -> None:
    """A daemon that starts with its task (a task file; a restart under systemd) beside a
    robot mid-segment 4 and latched: it holds first, and its first path is segment 5, starting
    where the robot's reference is. Beside an idle robot (segment -1) it starts at 1."""
    d, sent, r = _daemon()
    flags = wire.FLAG_LOCKSTEP | (wire.FLAG_WATCHDOG if robot_segment >= 0 else 0)
    for _ in range(3):
        rec = r.records(20, flags=flags)
        rec["segment"] = robot_segment
        rec["sigma"] = 0.4 if robot_segment >= 0 else 1.0
        d._message(0.0, wire.encode_state(rec))
    kinds = [c["kind"] for c in sent]
    paths = [c for c in sent if c["kind"] == "path"]
    assert paths, kinds
    assert paths[0]["segment"] == max(robot_segment, 0) + 1
    assert np.allclose(paths[0]["p"][0], rec["x_ref"][-1], atol=2e-6)
    if robot_segment >= 0:
        assert kinds.index("hold") < kinds.index("path")


@pytest.mark.parametrize("flag", [wire.FLAG_MOVING, wire.FLAG_HOLD])
def test_a_restarted_daemon_starts_in_hold_beside_a_robot_without_a_latch(flag: int) -> None:
    """The robot was moving (or held) on a previous daemon's path and reports no watchdog hold
    of its own (a lockstep robot, another driver): the new daemon holds before anything else,
    fresh state does not lift it, the tap gesture does, as one explicit resume."""
    d, sent, r = _daemon()
    flags = wire.FLAG_LOCKSTEP | flag
    for _ in range(100):  # two seconds of fresh, valid state
        rec = r.records(20, flags=flags)
        rec["segment"], rec["sigma"] = 4, 0.4
        d._message(0.0, wire.encode_state(rec))
    kinds = [c["kind"] for c in sent]
    assert kinds[0] == "hold" and sent[0]["reason"] == "inherited motion", kinds
    assert "resume" not in kinds and d.status()["hold"] is True
    st = d.status()
    assert st["counters"]["inherited_holds"] == 1
    assert any("did not send" in x for x in st["degraded"])
    tap = np.array([0.0, 25.0, 0.0])
    for on in ([True] * 16 + [False] * 50) * 2 + [False] * 40:  # 5 ms per message
        d._message(0.0, wire.encode_state(r.push_records(5, tap if on else np.zeros(3),
                                                         flags=flags)))
    resumes = [c for c in sent if c["kind"] == "resume"]
    assert len(resumes) == 1 and resumes[0]["explicit"] is True
    assert not any("did not send" in x for x in d.status()["degraded"])


def test_a_daemon_beside_a_robot_at_rest_does_not_hold() -> None:
    d, sent, r = _daemon()
    for _ in range(10):
        d._message(0.0, wire.encode_state(r.records(20)))
    assert not any(c["kind"] == "hold" for c in sent) and d.status()["hold"] is False
    assert any(c["kind"] == "path" for c in sent)
