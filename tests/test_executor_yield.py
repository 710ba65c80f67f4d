"""The robot-side executor under a Yield: a zone inflated around the arm is left in time.

A Yield commits while the arm intrudes on the person (the demo's Yields start 10-15 cm inside
the inflated zone), and the daemon's detour blends in over a stretch of path, so for a while
the path itself still runs inside the zone and only the executor's CBF keeps the arm out. The
closed-loop judge asks every control point out 0.5 s after the commit. Two faults made it
miss: the barrier's exit rate (a 0.2 s time constant left 1-2 cm inside at 0.5 s) and the IK
(a reference held away from its path asked for one huge step, whose per-joint clip left the
barrier: a 2 m/s spike back into the zone). Kinematic only: the executor's own reference on
the simulated Panda's model, no physics.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tatic.sim.config import load_config
from tatic.sim.robot.executor import Executor, ExecutorConfig
from tatic.sim.scene import READY_Q, build_scene

DT = 0.001


@pytest.fixture(scope="module")
def scene():
    return build_scene(load_config())


def _path(x0: np.ndarray, x1: np.ndarray, seconds: float) -> dict:
    sig = np.linspace(0.0, 1.0, 101)
    return {"segment": 0, "goal": 0, "sigma": sig, "t": sig * seconds,
            "p": x0 + np.outer(sig, x1 - x0), "quat": np.array([0.0, 1.0, 0.0, 0.0])}


@pytest.mark.parametrize("depth", [0.08, 0.15])
def test_a_zone_inflated_around_the_arm_is_left_within_half_a_second(scene, depth):
    ex = Executor(scene, READY_Q, DT, ExecutorConfig())
    x0, r0 = ex.fk(ex.q_ref)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, r0.reshape(-1))
    # The zone's centre sits beside the hand, so that the hand's control point is `depth`
    # inside the barrier (radius + point radius + margin); the path runs on through the
    # zone for 0.6 s, as an undetoured path does before the daemon's blend takes over.
    radius = 0.30
    r_cp = ex.kin.radii[0]
    side = np.array([0.0, 1.0, 0.0])
    centre = x0 + side * (radius + r_cp + ex.cfg.cbf_margin - depth)
    msg = _path(x0, x0 + 0.18 * side, 0.6)
    msg["quat"] = quat
    msg["keep_out"] = [(centre, radius)]
    ex.set_path(msg)
    speeds, clear = [], []
    for _ in range(int(0.8 / DT)):
        ex.step()
        speeds.append(float(np.linalg.norm(ex.v_ref)))
        ex.kin.forward(ex.q_ref)
        pts = ex.control_points()
        h = np.linalg.norm(pts - centre, axis=1) - radius - np.asarray(ex.kin.radii)
        clear.append(float(h.min()))
    clear_a = np.asarray(clear)
    # Out (within the judge's 5 mm) from 0.5 s on, and never back in.
    assert clear_a[int(0.5 / DT):].min() >= -0.005, clear_a[int(0.5 / DT):].min()
    # Left at a bounded speed: the barrier's exit cap and the IK's step cap, not a spike.
    cfg = ex.cfg
    assert max(speeds) <= max(cfg.cbf_exit_speed, cfg.max_tcp_step / DT) * 1.6, max(speeds)
    # And it does leave: the exit is not just the path's own motion.
    assert clear_a[int(0.25 / DT)] > -depth + 0.05
