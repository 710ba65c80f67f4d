"""Nominal Cartesian paths between layout targets, solved to joint references by IK.

The path is what a motion planner would hand the executor: a lift-transit-descend arc from
above the current component to above the planner's nominal target (the committed goal, or the
neutral waypoint between the candidates while the planner is ambiguous), with a minimum-jerk
time law and the hand's yaw turning from one object's orientation to the next. IK runs on a
σ-grid once per trajectory; the 1 kHz joint reference is a cubic Hermite interpolation of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tatic.errors import TaticError
from tatic.sim.config import TrajectoryConfig
from tatic.sim.layout import Layout
from tatic.sim.scene import READY_Q, Scene

Array = NDArray[np.float64]
_EYE6 = np.eye(6)
_EYE7 = np.eye(7)
# np.linalg.inv's own kernel, without the wrapper's type checks and error-state context (the
# damped 6x6 system is always float64 and well conditioned): the same LAPACK call.
_inv = np.linalg._umath_linalg.inv


@dataclass(frozen=True)
class Reference:
    """Everything the executor tracks, sampled at the control rate (N samples)."""

    t: Array  # (N,)
    sigma: Array  # (N,) path phase in [0, 1]
    x_ref: Array  # (N,3) reference TCP position
    quat_ref: Array  # (N,4) reference TCP orientation (w, x, y, z)
    v_ref: Array  # (N,3) reference TCP velocity
    q_ref: Array  # (N,7)
    qd_ref: Array  # (N,7)
    motion: tuple[int, int]  # first and last sample index of the motion
    length: float  # path length, m


def _wrap_gripper_yaw(y: Array | float) -> Array:
    # A parallel gripper is symmetric under a half turn: grasp yaw only matters mod pi.
    return (np.asarray(y) + np.pi / 2) % np.pi - np.pi / 2


def min_jerk(tau: Array) -> tuple[Array, Array]:
    tau = np.clip(tau, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    return s, ds


class IKSolver:
    """Damped least squares on position and orientation, null space pulled to a rest posture."""

    def __init__(self, scene: Scene) -> None:
        self.m = scene.model
        self.d = mujoco.MjData(self.m)
        self.site = scene.tcp_site
        self.lo = self.m.jnt_range[:7, 0] + 0.05
        self.hi = self.m.jnt_range[:7, 1] - 0.05
        self.jp = np.zeros((3, self.m.nv))
        self.jr = np.zeros((3, self.m.nv))

    def fk(self, q: Array) -> tuple[Array, Array]:
        self.d.qpos[:7] = q
        mujoco.mj_kinematics(self.m, self.d)
        return self.d.site_xpos[self.site].copy(), self.d.site_xmat[self.site].reshape(3, 3).copy()

    def solve(self, p: Array, r: Array, q0: Array, iters: int = 60, tol: float = 2e-6,
              posture_gain: float = 0.05) -> Array:
        # Runs ~1,500 times per trajectory, so it avoids numpy's per-call overhead on 3x3 and
        # 6x7 operands (scalar maths on Python floats, the inverse's gufunc called directly,
        # preallocated buffers); every operation and its order are those of the plain
        # formulation, so the results are the same bits.
        q = q0.copy()
        err = np.inf
        m, d, site = self.m, self.d, self.site
        qpos = d.qpos
        pc = d.site_xpos[site]
        rc_flat = d.site_xmat[site]
        b = r.tolist()
        j = np.empty((6, 7))
        jp, jr = self.jp, self.jr
        e = np.empty(6)
        damp = 1e-4 * _EYE6
        for _ in range(iters):
            qpos[:7] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            a = rc_flat.reshape(3, 3).tolist()
            # Orientation error 0.5 * sum_i rc_i x r_i, written out (np.cross is slow here).
            e[:3] = p - pc
            e[3] = 0.5 * (a[1][0] * b[2][0] - a[2][0] * b[1][0] + a[1][1] * b[2][1]
                          - a[2][1] * b[1][1] + a[1][2] * b[2][2] - a[2][2] * b[1][2])
            e[4] = 0.5 * (a[2][0] * b[0][0] - a[0][0] * b[2][0] + a[2][1] * b[0][1]
                          - a[0][1] * b[2][1] + a[2][2] * b[0][2] - a[0][2] * b[2][2])
            e[5] = 0.5 * (a[0][0] * b[1][0] - a[1][0] * b[0][0] + a[0][1] * b[1][1]
                          - a[1][1] * b[0][1] + a[0][2] * b[1][2] - a[1][2] * b[0][2])
            err = math.sqrt(float(e.dot(e)))  # = np.linalg.norm(e)
            if err < tol:
                break
            mujoco.mj_jacSite(m, d, jp, jr, site)
            j[:3] = jp[:, :7]
            j[3:] = jr[:, :7]
            pinv = j.T @ _inv(j @ j.T + damp)
            # Null-space posture keeps the elbow where a person expects it across a path.
            dq = pinv @ e + (_EYE7 - pinv @ j) @ (posture_gain * (READY_Q - q))
            q = np.minimum(np.maximum(q + dq, self.lo), self.hi)  # = np.clip
        if err > 1e-3:
            raise TaticError(f"IK did not converge (error {err:.2e}); target out of reach")
        return q


def hermite(x_grid: Array, y: Array, x: Array) -> tuple[Array, Array]:
    """Cubic Hermite interpolation on a uniform grid, tangents by central differences."""
    n = x_grid.size
    h = x_grid[1] - x_grid[0]
    dy = np.gradient(y, h, axis=0)
    u = np.clip((x - x_grid[0]) / h, 0.0, n - 1 - 1e-12)
    i = np.minimum(u.astype(int), n - 2)
    s = (u - i)[:, None]
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    val = h00 * y[i] + h10 * h * dy[i] + h01 * y[i + 1] + h11 * h * dy[i + 1]
    d00 = (6 * s**2 - 6 * s) / h
    d10 = 3 * s**2 - 4 * s + 1
    d01 = (-6 * s**2 + 6 * s) / h
    d11 = 3 * s**2 - 2 * s
    der = d00 * y[i] + d10 * dy[i] + d01 * y[i + 1] + d11 * dy[i + 1]
    return val, der


def _rz(yaw: float) -> Array:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def plan_reference(scene: Scene, lay: Layout, cfg: TrajectoryConfig, dt: float,
                   rng: np.random.Generator) -> tuple[Reference, Array]:
    """Sample path parameters, solve IK, and return the 1 kHz reference and the σ-grid path."""
    ik = IKSolver(scene)
    _, r_ready = ik.fk(READY_Q)
    # The planner's nominal target: the committed goal, or the neutral waypoint between the
    # candidates while it has not committed (tatic.planner.PlannerState.target).
    h0, h1 = rng.uniform(*cfg.hover_height, 2)
    arch = rng.uniform(*cfg.arch_height)
    p0 = lay.components[lay.start] + np.array([0.0, 0.0, h0])
    p1 = np.asarray(lay.target, float) + np.array([0.0, 0.0, h1])
    y0 = float(_wrap_gripper_yaw(lay.component_yaw[lay.start]))
    y1 = float(_wrap_gripper_yaw(lay.target_yaw))
    dy = float(_wrap_gripper_yaw(y1 - y0))

    sg = np.linspace(0.0, 1.0, cfg.ik_waypoints)
    path = p0 + np.outer(sg, p1 - p0)
    path[:, 2] += 4.0 * arch * sg * (1.0 - sg)
    yaw_g = y0 + dy * sg
    # Start from the rest posture turned towards the start so the first solve lands in the
    # natural elbow-up branch.
    q = READY_Q.copy()
    q[0] = np.arctan2(p0[1], p0[0])
    qs = np.empty((sg.size, 7))
    for i in range(sg.size):
        q = ik.solve(path[i], _rz(yaw_g[i]) @ r_ready, q, iters=300 if i == 0 else 12)
        qs[i] = q
    if np.max(np.abs(np.diff(qs, axis=0))) > 0.2:
        raise TaticError("IK branch jump along the path")

    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    speed = rng.uniform(*cfg.mean_speed)
    t_motion = max(cfg.min_motion_s, length / speed)
    n_pre = round(cfg.pre_roll_s / dt)
    n_mot = round(t_motion / dt)
    n_post = round(cfg.post_roll_s / dt)
    n = n_pre + n_mot + n_post
    t = np.arange(n) * dt
    tau = (np.arange(n) - n_pre) / n_mot
    sigma, dsig = min_jerk(tau)
    sigma_dot = np.where((tau > 0) & (tau < 1), dsig / t_motion, 0.0)

    q_ref, dq_ds = hermite(sg, qs, sigma)
    qd_ref = dq_ds * sigma_dot[:, None]
    x_ref = p0 + np.outer(sigma, p1 - p0)
    x_ref[:, 2] += 4.0 * arch * sigma * (1.0 - sigma)
    dx_ds = np.tile(p1 - p0, (n, 1))
    dx_ds[:, 2] += 4.0 * arch * (1.0 - 2.0 * sigma)
    v_ref = dx_ds * sigma_dot[:, None]
    yaw = y0 + dy * sigma
    q_ready = np.empty(4)
    mujoco.mju_mat2Quat(q_ready, r_ready.reshape(-1))
    quat = quat_mul_z(yaw, q_ready)
    ref = Reference(t=t, sigma=sigma, x_ref=x_ref, quat_ref=quat, v_ref=v_ref, q_ref=q_ref,
                    qd_ref=qd_ref, motion=(n_pre, n_pre + n_mot), length=length)
    return ref, path


def quat_mul_z(yaw: Array, q: Array) -> Array:
    """(w,x,y,z) of Rz(yaw) * q for a batch of yaws: the hand turned about world z."""
    c, s = np.cos(yaw / 2.0), np.sin(yaw / 2.0)
    w, x, y, z = q
    return np.column_stack([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w])


def hold_rate(n: int, k_release: int, k_resume: int, ramp: int) -> Array:
    """Phase rate r[k] in [0, 1] of a Stop hold: 1, a cosine ramp to 0 after the release,
    0 until the resume, a cosine ramp back to 1."""
    r = np.ones(n)
    k_stop = min(k_release + ramp, n)
    r[k_release:k_stop] = 0.5 + 0.5 * np.cos(np.pi * np.arange(k_stop - k_release) / ramp)
    r[k_stop:k_resume] = 0.0
    k_go = min(k_resume + ramp, n)
    r[k_resume:k_go] = 0.5 - 0.5 * np.cos(np.pi * np.arange(k_go - k_resume) / ramp)
    return r


def with_hold(ref: Reference, k_release: int, hold_samples: int, ramp: int,
              dt: float) -> tuple[Reference, int]:
    """The reference as the daemon's Stop would make it: the phase slows to rest after
    `k_release`, stays held for `hold_samples`, then resumes; the rest of the motion is
    unchanged, only later. Returns the new reference and the sample where resuming starts."""
    n0 = ref.t.size
    k_resume = k_release + ramp + hold_samples
    # Lost phase during both ramps is ramp/2 each; extend the recording by what was lost.
    n = n0 + hold_samples + ramp
    r = hold_rate(n, k_release, k_resume, ramp)
    tau = np.concatenate([[0.0], np.cumsum(r[:-1])])  # warped sample index
    src = np.arange(n0, dtype=float)
    tau = np.minimum(tau, n0 - 1)

    def warp(a: Array, rate: bool = False) -> Array:
        out = np.column_stack([np.interp(tau, src, a[:, j]) for j in range(a.shape[1])])
        return out * r[:, None] if rate else out

    quat = warp(ref.quat_ref)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    sigma = np.interp(tau, src, ref.sigma)
    m0, m1 = ref.motion
    new = Reference(t=np.arange(n) * dt, sigma=sigma, x_ref=warp(ref.x_ref), quat_ref=quat,
                    v_ref=warp(ref.v_ref, True), q_ref=warp(ref.q_ref),
                    qd_ref=warp(ref.qd_ref, True),
                    motion=(m0, m1 + hold_samples + ramp if m1 > k_release else m1),
                    length=ref.length)
    return new, k_resume
