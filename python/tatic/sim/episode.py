"""One episode: the arm tracks its nominal reference at 1 kHz while the human pushes once.

The nominal reference is not adapted to the push (the recording is the raw interaction that
tatic must interpret; adaptation is the daemon's job), with one exception: after a Stop push
is released the reference holds as the daemon's Stop would, so the person's resume taps have a
hold to end (`tatic.sim.trajectory.with_hold`). The hot loop does four array copies
and two MuJoCo calls per step; everything else is vectorised before or after it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tatic.sim import sensors
from tatic.sim.config import SensorConfig
from tatic.sim.human import HumanPlan
from tatic.sim.layout import Layout
from tatic.sim.scene import MAX_COMPONENTS, Scene
from tatic.sim.trajectory import Reference

Array = NDArray[np.float64]


@dataclass
class Recording:
    q: Array  # true joint positions (N,7)
    qd: Array
    tau: Array  # torque the joints apply (N,7) = what an ideal torque sensor reads
    ee_pos: Array  # (N,3) true TCP
    ee_quat: Array  # (N,4)
    point: Array  # (N,3) world contact point (NaN when no contact)
    force: Array  # (N,3) world force applied by the human (0 when no contact)


def place_markers(scene: Scene, data: mujoco.MjData, lay: Layout) -> None:
    for k in range(MAX_COMPONENTS):
        pos = lay.components[k] if k < lay.components.shape[0] else np.array([0, 0, -5.0])
        data.mocap_pos[scene.component_mocap[k]] = pos + np.array([0, 0, 0.015])
        y = lay.component_yaw[k] if k < lay.components.shape[0] else 0.0
        data.mocap_quat[scene.component_mocap[k]] = [np.cos(y / 2), 0, 0, np.sin(y / 2)]
    for i, c in enumerate(lay.candidates):
        data.mocap_pos[scene.goal_mocap[i]] = lay.components[c] + np.array([0, 0, 0.05])
    data.mocap_pos[scene.hw_mocap] = lay.hw_centre
    scene.model.geom_size[scene.hw_geom, 0] = lay.hw_radius


def simulate(scene: Scene, ref: Reference, plan: HumanPlan | None,
             lay: Layout | None = None) -> Recording:
    """Run the episode at 1 kHz. A plan with its own reference (a Stop hold) is run on it."""
    if plan is not None and plan.reference is not None:
        ref = plan.reference
    m = scene.model
    d = mujoco.MjData(m)
    if lay is not None:
        place_markers(scene, d, lay)
    n = ref.t.size
    d.qpos[:7] = ref.q_ref[0]
    d.qvel[:] = 0.0
    ctrl = np.ascontiguousarray(np.hstack([ref.q_ref, ref.qd_ref]))
    q = np.empty((n, 7))
    qd = np.empty((n, 7))
    tau = np.empty((n, 7))
    ee = np.empty((n, 3))
    ee_mat = np.empty((n, 9))
    point = np.full((n, 3), np.nan)
    force = np.zeros((n, 3))
    site = scene.tcp_site
    # Per sample: which touch acts (-1 none); touches never overlap in time.
    active = np.full(n, -1, np.int64)
    touches = plan.touches() if plan is not None else []
    for i, tch in enumerate(touches):
        a, b = tch.k_on, min(tch.k_off, n)
        active[a:b] = i
        force[a:b] = tch.force[: b - a]
    bodies = [int(scene.link_body[t.link]) for t in touches]
    zero3 = np.zeros(3)
    step1, step2, apply_ft = mujoco.mj_step1, mujoco.mj_step2, mujoco.mj_applyFT
    xpos, xmat, qfrc_applied = d.xpos, d.xmat, d.qfrc_applied
    prev = -1
    for k in range(n):
        step1(m, d)
        q[k] = d.qpos
        qd[k] = d.qvel
        ee[k] = d.site_xpos[site]
        ee_mat[k] = d.site_xmat[site]
        i = active[k]
        if i >= 0:
            # The force acts at a point fixed on the link, evaluated at this step's pose.
            body = bodies[i]
            p = xpos[body] + xmat[body].reshape(3, 3) @ touches[i].point_local
            point[k] = p
            qfrc_applied[:] = 0.0
            apply_ft(m, d, force[k], zero3, p, body, qfrc_applied)
        elif prev >= 0:
            qfrc_applied[:] = 0.0
        prev = i
        d.ctrl[:] = ctrl[k]
        step2(m, d)
        tau[k] = d.qfrc_actuator
    quat = np.empty((n, 4))
    for k in range(n):
        mujoco.mju_mat2Quat(quat[k], ee_mat[k])
    return Recording(q=q, qd=qd, tau=tau, ee_pos=ee, ee_quat=quat, point=point, force=force)


@dataclass
class Measured:
    q: Array
    qd: Array
    tau: Array
    torque_bias: Array


def measure(rec: Recording, cfg: SensorConfig, dt: float, rng: np.random.Generator) -> Measured:
    qm = sensors.measure_position(rec.q, cfg, rng)
    qdm = sensors.firmware_velocity(qm, cfg, dt)
    taum, bias = sensors.measure_torque(rec.tau, cfg, rng)
    return Measured(q=qm, qd=qdm, tau=taum, torque_bias=bias)
