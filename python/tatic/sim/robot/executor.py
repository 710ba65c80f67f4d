"""The robot side's trajectory executor: path commands -> a 1 kHz joint reference.

This is what a real arm's driver does with tatic's commands: it follows the end-effector path
with its own IK (closed-loop inverse kinematics on the reference, one damped least-squares step
per tick, null space pulled to a rest posture), warps time by the speed scale, ramps to a
standstill on hold, and runs a CBF velocity filter (tatic.adapt.cbf) that keeps the hand,
wrist and forearm out of any keep-out ball the path carries. The impedance controller then
tracks (q_ref, qd_ref); a push moves the arm compliantly around that reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from tatic.adapt.cbf import barrier_rows, filter_step
from tatic.sim.robot_files import ARM_LINKS
from tatic.sim.scene import READY_Q, Scene

Array = NDArray[np.float64]
_EYE6 = np.eye(6)
_EYE7 = np.eye(7)
# Control points kept out of keep-out zones: (body name or "tcp", radius of the body there).
CONTROL_POINTS = (("tcp", 0.02), ("panda_hand", 0.06), ("panda_link7", 0.05),
                  ("panda_link6", 0.06), ("panda_link5", 0.06))


@dataclass(frozen=True)
class ExecutorConfig:
    stop_ramp_s: float = 0.05  # hold: speed scale from 1 to 0 in this time
    speed_ramp_s: float = 0.2  # other speed changes: 0 -> 1 in this time
    cbf_gamma: float = 0.005  # per tick: a violated barrier recovers with a 0.2 s time constant
    cbf_activate: float = 0.1  # m: rows only for points this close to a zone
    cbf_margin: float = 0.005  # m added to each zone on the robot side
    posture_gain: float = 0.02
    max_joint_step: float = 0.002  # rad per tick (2 rad/s): the IK never jumps


def quat_to_mat(q: Array) -> Array:
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, float))
    return m.reshape(3, 3)


class Executor:
    def __init__(self, scene: Scene, q0: Array, dt: float, cfg: ExecutorConfig) -> None:
        self.m = scene.model
        self.d = mujoco.MjData(self.m)
        self.site = scene.tcp_site
        self.dt = dt
        self.cfg = cfg
        self.lo = self.m.jnt_range[:7, 0] + 0.05
        self.hi = self.m.jnt_range[:7, 1] - 0.05
        self.jp = np.zeros((3, self.m.nv))
        self.jr = np.zeros((3, self.m.nv))
        self.cp_body = [(-1 if n == "tcp" else self.m.body(n).id, r) for n, r in CONTROL_POINTS]
        self.q_ref = np.asarray(q0, float).copy()
        self.qd_ref = np.zeros(7)
        x, r = self.fk(self.q_ref)
        self.x_ref = x
        self.x_des = x.copy()
        self.r_des = r
        self.v_ref = np.zeros(3)
        self.segment = -1
        self.goal = -1
        self.sig = np.array([0.0, 1.0])
        self.t = np.array([0.0, 1.0])
        self.p = np.vstack([x, x])
        self.tau = 1.0
        self.sigma = 1.0
        self.speed_cmd = 1.0
        self.speed = 1.0
        self.hold = False
        self.watchdog = False
        self.zones: list[tuple[Array, float]] = []
        self.first_path: dict[int, Array] = {}  # the nominal of each segment, as first seen
        self.first_sigma: dict[int, Array] = {}
        self.arrivals = 0
        self._arrived_seg = -1

    def fk(self, q: Array) -> tuple[Array, Array]:
        self.d.qpos[:7] = q
        mujoco.mj_kinematics(self.m, self.d)
        return self.d.site_xpos[self.site].copy(), self.d.site_xmat[self.site].reshape(3, 3).copy()

    # ------------------------------------------------------------------ commands
    def set_path(self, msg: dict[str, Any]) -> None:
        seg = int(msg["segment"])
        sig, t, p = msg["sigma"], msg["t"], msg["p"]
        if seg == self.segment:
            # An update of the segment being executed: keep the progress along sigma.
            self.sig, self.t, self.p = sig, t, p
            self.tau = float(np.interp(self.sigma, sig, t))
        else:
            self.segment = seg
            self.goal = int(msg.get("goal", -1))
            self.sig, self.t, self.p = sig, t, p
            self.tau = 0.0
            self.sigma = 0.0
            self.first_path[seg] = p.copy()
            self.first_sigma[seg] = sig.copy()
        self.r_des = quat_to_mat(msg["quat"])
        self.zones = list(msg.get("keep_out") or [])

    def moving(self) -> bool:
        return self.sigma < 1.0 - 1e-9

    # ------------------------------------------------------------------ per tick
    def step(self) -> None:
        c = self.cfg
        target = 0.0 if (self.hold or self.watchdog) else self.speed_cmd
        ramp = c.stop_ramp_s if target < self.speed else c.speed_ramp_s
        dmax = self.dt / ramp
        self.speed += float(np.clip(target - self.speed, -dmax, dmax))
        self.tau = min(self.tau + self.dt * self.speed, float(self.t[-1]))
        self.sigma = float(np.interp(self.tau, self.t, self.sig))
        if self.sigma >= 1.0 - 1e-9 and self._arrived_seg != self.segment and self.segment >= 0:
            self._arrived_seg = self.segment
            self.arrivals += 1
        x_des = np.array([np.interp(self.sigma, self.sig, self.p[:, i]) for i in range(3)])
        self._ik(x_des)
        x_new, _ = self.fk(self.q_ref)
        self.v_ref = (x_new - self.x_ref) / self.dt
        self.x_ref = x_new
        self.x_des = x_des

    def _ik(self, x_des: Array) -> None:
        m, d = self.m, self.d
        q = self.q_ref
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        pc = d.site_xpos[self.site]
        rc = d.site_xmat[self.site].reshape(3, 3)
        e_rot = 0.5 * (np.cross(rc[:, 0], self.r_des[:, 0]) + np.cross(rc[:, 1], self.r_des[:, 1])
                       + np.cross(rc[:, 2], self.r_des[:, 2]))
        e = np.concatenate([x_des - pc, e_rot])
        mujoco.mj_jacSite(m, d, self.jp, self.jr, self.site)
        j = np.vstack([self.jp[:, :7], self.jr[:, :7]])
        pinv = j.T @ np.linalg.inv(j @ j.T + 1e-4 * _EYE6)
        dq = pinv @ e + (_EYE7 - pinv @ j) @ (self.cfg.posture_gain * (READY_Q - q))
        if self.zones:
            dq = self._cbf(dq)
        dq = np.clip(dq, -self.cfg.max_joint_step, self.cfg.max_joint_step)
        q_new = np.clip(q + dq, self.lo, self.hi)
        self.qd_ref = (q_new - q) / self.dt
        self.q_ref = q_new

    def control_points(self) -> Array:
        """World positions of the control points at the current MjData pose (n, 3)."""
        d = self.d
        return np.array([d.site_xpos[self.site] if b < 0 else d.xpos[b]
                         for b, _ in self.cp_body])

    def control_points_of(self, d: mujoco.MjData) -> Array:
        """The same control points on another MjData (the physical arm, for the log)."""
        return np.array([d.site_xpos[self.site] if b < 0 else d.xpos[b]
                         for b, _ in self.cp_body])

    def _cbf(self, dq: Array) -> Array:
        m, d = self.m, self.d
        pts = self.control_points()
        rows_a, rows_b = [], []
        for centre, radius in self.zones:
            for i, (b, r) in enumerate(self.cp_body):
                h = float(np.linalg.norm(pts[i] - centre)) - (radius + r + self.cfg.cbf_margin)
                if h >= self.cfg.cbf_activate:
                    continue
                jac = np.zeros((3, m.nv))
                if b < 0:
                    mujoco.mj_jacSite(m, d, jac, None, self.site)
                else:
                    mujoco.mj_jacBody(m, d, jac, None, b)
                a, bb = barrier_rows(pts[i:i + 1], jac[None, :, :7], centre,
                                     radius + r + self.cfg.cbf_margin, self.cfg.cbf_gamma,
                                     self.cfg.cbf_activate)
                rows_a.append(a)
                rows_b.append(bb)
        if not rows_a:
            return dq
        return filter_step(dq, np.vstack(rows_a), np.concatenate(rows_b))


def link_names() -> tuple[str, ...]:
    return ARM_LINKS
