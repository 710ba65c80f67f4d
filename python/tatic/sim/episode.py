"""One episode: the arm tracks its nominal reference at 1 kHz while the human pushes once.

The nominal reference is not adapted to the push (the recording is the raw interaction that
tatic must interpret; adaptation is the daemon's job), with one exception: after a Stop push
is released the reference holds as the daemon's Stop would, so the person's resume taps have a
hold to end (`tatic.sim.trajectory.with_hold`). The hot loop does five array copies and one
MuJoCo call per untouched step (two while touched); everything else is vectorised before or
after it.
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
from tatic.sim.scene import MAX_COMPONENTS, N_SENSORDATA, SENSOR_SLICES, Scene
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


def mat2quat(mat: Array) -> Array:
    """(N, 9) row-major rotation matrices -> (N, 4) quaternions (w, x, y, z): MuJoCo's
    `mju_mat2Quat`, vectorised. Every branch, operation and its order are MuJoCo's (the
    largest component first, then `mju_normalize4`, whose dot product sums in pairs and which
    rescales only when the norm is off 1 by more than mjMINVAL), so the bits are the same;
    `tests/test_generator_exact.py` holds it to that. A per-sample call cost 3 ms per episode."""
    m = np.asarray(mat, float)
    q = np.empty((m.shape[0], 4))
    m0, m4, m8 = m[:, 0], m[:, 4], m[:, 8]
    c0 = m0 + m4 + m8 > 0
    c1 = ~c0 & (m0 > m4) & (m0 > m8)
    c2 = ~c0 & ~c1 & (m4 > m8)
    c3 = ~c0 & ~c1 & ~c2
    # (the largest component's index, its radicand's signs, and the other three as
    # (i, j, sign of j) in 0.25 * (m[i] +/- m[j]) / largest)
    cases = ((c0, 0, (1, 1, 1), ((7, 5, -1), (2, 6, -1), (3, 1, -1))),
             (c1, 1, (1, -1, -1), ((7, 5, -1), (1, 3, 1), (2, 6, 1))),
             (c2, 2, (-1, 1, -1), ((2, 6, -1), (1, 3, 1), (5, 7, 1))),
             (c3, 3, (-1, -1, 1), ((3, 1, -1), (2, 6, 1), (5, 7, 1))))
    for sel, big, (s0, s4, s8), others in cases:
        a = m[sel]
        r = 1 + a[:, 0] if s0 > 0 else 1 - a[:, 0]
        r = r + a[:, 4] if s4 > 0 else r - a[:, 4]
        r = r + a[:, 8] if s8 > 0 else r - a[:, 8]
        qb = 0.5 * np.sqrt(r)
        rows = np.empty((a.shape[0], 4))
        rows[:, big] = qb
        rest = [c for c in range(4) if c != big]
        for col, (i, j, sj) in zip(rest, others, strict=True):
            rows[:, col] = 0.25 * (a[:, i] + a[:, j] if sj > 0 else a[:, i] - a[:, j]) / qb
        q[sel] = rows
    # (the largest component is >= 0.5, so MuJoCo's zero-norm case cannot occur)
    norm = np.sqrt((q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1])
                   + (q[:, 2] * q[:, 2] + q[:, 3] * q[:, 3]))
    fix = np.abs(norm - 1) > MJ_MINVAL
    q[fix] *= (1.0 / norm[fix])[:, None]
    return q


MJ_MINVAL = 1e-15  # MuJoCo's mjMINVAL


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
    rows = np.empty((n, N_SENSORDATA))
    point = np.full((n, 3), np.nan)
    force = np.zeros((n, 3))
    # Per sample: which touch acts (-1 none); touches never overlap in time.
    active = np.full(n, -1, np.int64)
    touches = plan.touches() if plan is not None else []
    for i, tch in enumerate(touches):
        a, b = tch.k_on, min(tch.k_off, n)
        active[a:b] = i
        force[a:b] = tch.force[: b - a]
    # Each touch's link pose, bound once (each attribute read of the bindings builds a new
    # numpy view, which at 1 kHz costs more than the arithmetic).
    link_pose = [(d.xpos[int(scene.link_body[t.link])],
                  d.xmat[int(scene.link_body[t.link])].reshape(3, 3), t.point_local,
                  int(scene.link_body[t.link])) for t in touches]
    zero3 = np.zeros(3)
    step, step1, step2, apply_ft = mujoco.mj_step, mujoco.mj_step1, mujoco.mj_step2, \
        mujoco.mj_applyFT
    qfrc_applied, d_ctrl, sensordata = d.qfrc_applied, d.ctrl, d.sensordata
    act = active.tolist()
    prev = -1
    for k in range(n):
        i = act[k]
        if i < 0:
            # Untouched: one mj_step (the same computation as mj_step1 + mj_step2, the same
            # bits, in less time).
            if prev >= 0:
                qfrc_applied[:] = 0.0
            d_ctrl[:] = ctrl[k]
            step(m, d)
        else:
            # Touched: the force acts at a point fixed on the link, evaluated at this step's
            # pose, so the step is split to apply it between the two halves.
            step1(m, d)
            pos, rot, local, body = link_pose[i]
            p = pos + rot @ local
            point[k] = p
            qfrc_applied[:] = 0.0
            apply_ft(m, d, force[k], zero3, p, body, qfrc_applied)
            d_ctrl[:] = ctrl[k]
            step2(m, d)
        prev = i
        # The scene's sensors: q, qd and the TCP pose of this step's state (before it was
        # integrated), the torque the joints applied during it.
        rows[k] = sensordata
    sl = SENSOR_SLICES
    q, qd, tau = rows[:, sl["q"]].copy(), rows[:, sl["qd"]].copy(), rows[:, sl["tau"]].copy()
    ee = rows[:, sl["ee_pos"]].copy()
    # The x, y, z axes are the columns of the row-major site_xmat.
    ee_mat = rows[:, sl["ee_axes"]].reshape(n, 3, 3).transpose(0, 2, 1).reshape(n, 9)
    quat = mat2quat(ee_mat)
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
