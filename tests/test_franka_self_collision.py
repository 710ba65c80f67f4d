"""The Franka driver's executor never drives the FR3's hand into the arm's own base.

Found in `tatic demo --robot franky-sim --engine model`: a Yield's detour away from the person
(O_hw in front of the robot) swung the path back over the robot's base, the hand's finger
pressed into link 1 (franky-sim's collision meshes), and the daemon read that lasting contact
(~45 N at the wrist) as a Stop, then could not tell the person's resume taps from it: the arm
stayed held for the rest of the run. A real FR3 would have stopped on its self-collision
reflex instead. The executor now keeps its control points out of a capsule around the base
(`executor.self_capsules`, tatic.drivers.fr3.FR3_BODY_CAPSULES) whatever path it is sent.

Kinematic: the driver's own kinematics (the connected robot's model, tatic.drivers.fr3) on
franky-sim's FR3, the executor's reference stepped by the test; self-contact is what
franky-sim's MuJoCo (its collision meshes) reports at that reference.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

pytest.importorskip("franky", reason="the franka extra is not installed")
pytest.importorskip("franky_sim", reason="franky-sim is not installed (pip install "
                    "'tatic[franka-sim]')")

HERE = Path(__file__).resolve().parent
DT = 1e-3


@pytest.fixture(scope="module")
def fr3():
    """(the connected FR3's kinematics as the driver builds it, its start q, franky-sim's
    MuJoCo model and data of the same arm)."""
    import franky
    from franky_sim.mujoco_simulator import FrankaMujocoRobot, MujocoSimulator

    from tatic.drivers.fr3 import FrankyKinematics
    from tatic.sim.robot.franky_world import start_pose

    server = subprocess.Popen([sys.executable, str(HERE / "franky_server.py")],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = server.stdout.readline()
        assert first.startswith("READY "), first + server.stderr.read()
        ip = first.split()[1]
        assert ip.startswith("127."), ip  # loopback only
        robot = franky.Robot(ip, realtime_config=franky.RealtimeConfig.Ignore)
        state = robot.state
        kin = FrankyKinematics(robot.model, state.F_T_EE, state.EE_T_K, franky.Frame)
        # The default scenario's start: 14 cm over its first component, as `tatic demo
        # --robot franky-sim` starts the arm.
        q0 = start_pose(FrankaMujocoRobot(), np.array([0.32, -0.42, 0.14]))
        with MujocoSimulator() as sim:
            arm = sim.add_robot(initial_q=tuple(q0))
            sim.start()
            yield kin, q0, sim.model, sim.data, arm._qpos_addrs
        del robot
    finally:
        server.kill()
        server.wait(10)


def _over_the_base(x0: np.ndarray, quat: np.ndarray) -> dict:
    """One segment from the default scenario's start (over the side panel screw) toward the
    fan, swung back over the robot's base on the way: the shape of the detour that pressed
    the hand into link 1 (its TCP passed 5-8 cm from the base's axis at z 0.33 m)."""
    knots = np.array([x0, [0.31, -0.19, 0.19], [0.06, 0.0, 0.33], [0.30, 0.22, 0.14]])
    sig = np.linspace(0.0, 1.0, 301)
    at = np.linspace(0.0, 1.0, len(knots))
    p = np.stack([np.interp(sig, at, knots[:, i]) for i in range(3)], axis=1)
    return {"segment": 0, "goal": 0, "sigma": sig, "t": sig * 3.0, "p": p, "quat": quat}


def _self_contacts(model: mujoco.MjModel, data: mujoco.MjData) -> list[tuple[str, str, float]]:
    """Contacts between two bodies of the arm (the two fingers touching each other aside)."""
    out = []
    for c in data.contact[:data.ncon]:
        b1 = model.body(model.geom_bodyid[c.geom1]).name
        b2 = model.body(model.geom_bodyid[c.geom2]).name
        if {b1, b2} <= {"robot0_left_finger", "robot0_right_finger"}:
            continue
        if b1.startswith("robot0_") and b2.startswith("robot0_"):
            out.append((b1, b2, float(c.dist)))
    return out


def _clearance(ex, capsule) -> float:
    """Least distance of a control point to the capsule's surface, less its own radius."""
    a, b, radius = np.asarray(capsule[:3]), np.asarray(capsule[3:6]), capsule[6]
    ex.kin.forward(ex.q_ref)
    pts = ex.control_points()
    s = np.clip((pts - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    d = np.linalg.norm(pts - (a + s[:, None] * (b - a)), axis=1)
    return float(np.min(d - radius - np.asarray(ex.kin.radii)))


def _run(fr3, capsules) -> tuple[list, object, np.ndarray, float]:
    from dataclasses import replace

    from tatic.drivers.cli import load_franka_config
    from tatic.drivers.executor import Executor, mat_to_quat

    kin, q0, model, data, addrs = fr3
    cfg = replace(load_franka_config(None, {"robot_ip": "127.0.0.1"}).executor,
                  self_capsules=capsules)
    ex = Executor(kin, q0, DT, cfg)
    x0, r0 = ex.fk(ex.q_ref)
    ex.set_path(_over_the_base(x0, mat_to_quat(r0)))
    from tatic.drivers.fr3 import FR3_BODY_CAPSULES

    contacts, speeds, clear = [], [], np.inf
    for k in range(int(3.5 / DT)):
        ex.step()
        speeds.append(float(np.linalg.norm(ex.v_ref)))
        if k % 10 == 0:
            data.qpos[addrs] = ex.q_ref
            mujoco.mj_forward(model, data)
            contacts += [(k * DT, *c) for c in _self_contacts(model, data)]
            clear = min(clear, _clearance(ex, FR3_BODY_CAPSULES[0]))
    return contacts, ex, np.asarray(speeds), clear


def test_the_shipped_capsule_keeps_the_hand_off_the_base(fr3):
    from tatic.drivers.cli import load_franka_config
    from tatic.drivers.fr3 import FR3_BODY_CAPSULES

    shipped = load_franka_config(None, {"robot_ip": "127.0.0.1"}).executor.self_capsules
    assert shipped == FR3_BODY_CAPSULES  # the TOML and the dataclass default agree

    # Without the capsule the same path presses the hand into the arm: the test can fail.
    bare, _, _, clear_bare = _run(fr3, ())
    assert bare, "the test path no longer reaches the base; it checks nothing"

    contacts, ex, speeds, clear = _run(fr3, shipped)
    assert not contacts, contacts[:5]
    # The reference bends around the base, then rejoins its path: the segment ends at its
    # goal, with no spike on the way (the barrier's exit cap, the IK's step cap).
    assert ex.sigma >= 1.0 - 1e-9
    assert np.linalg.norm(ex.x_ref - ex.p[-1]) < 0.01, ex.x_ref
    cfg = ex.cfg
    assert speeds.max() <= max(cfg.cbf_exit_speed, cfg.max_tcp_step / DT) * 1.6, speeds.max()
    # And it bent: no control point entered the capsule (the path's via point is 5 cm from
    # the axis, far inside it), beyond the barrier's discrete-time slack.
    assert clear >= -0.003 and clear_bare < -0.1, (clear, clear_bare)
    print(f"without the capsule: {len(bare)} self-contacts, first {bare[0]}, clearance "
          f"{clear_bare:.3f} m; with it: none, clearance {clear:.3f} m; peak reference speed "
          f"{speeds.max():.2f} m/s")


def test_a_bad_capsule_is_one_clear_config_error():
    from tatic.drivers.cli import load_franka_config
    from tatic.errors import TaticError

    with pytest.raises(TaticError, match="self_capsules"):
        load_franka_config(None, {"robot_ip": "127.0.0.1",
                                  "executor": {"self_capsules": [[0.0, 0.0, 0.3]]}})
