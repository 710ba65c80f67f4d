"""The robot side's trajectory executor: path commands -> a 1 kHz joint reference.

This is what every robot process does with tatic's commands (`tatic sim` and the real-arm
drivers alike): it follows the end-effector path with its own IK (closed-loop inverse
kinematics on the reference, one damped least-squares step per tick, null space pulled to a
rest posture), warps time by the speed scale, ramps to a standstill on hold, and runs a CBF
velocity filter (tatic.adapt.cbf) that keeps the hand, wrist and forearm out of any keep-out
ball the path carries. The robot's joint impedance controller then tracks (q_ref, qd_ref); a
push moves the arm compliantly around that reference.

The executor knows the arm only through a `Kinematics` (forward kinematics and Jacobians of the
TCP and of a few control points): the simulator gives it MuJoCo's, a Franka driver the robot's
own model. One tick is one `dt` of the robot's clock, so the time warp follows the robot's time,
never the wall clock of whoever steps it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from tatic.adapt.cbf import barrier_rows, filter_step
from tatic.errors import TaticError

Array = NDArray[np.float64]
_EYE6 = np.eye(6)


@dataclass(frozen=True)
class ExecutorConfig:
    stop_ramp_s: float = 0.05  # hold: speed scale from 1 to 0 in this time
    speed_ramp_s: float = 0.2  # other speed changes: 0 -> 1 in this time
    cbf_gamma: float = 0.005  # per tick: the approach to a zone is damped with a 0.2 s time
    # constant (at most 5 h m/s at a distance h)
    cbf_recover: float = 0.02  # per tick: a point inside a zone leaves it with a 50 ms time
    # constant (a Yield inflates the zone around the arm: the judge asks it out within 0.5 s,
    # and the compliant arm lags its reference; at 0.1 s the arm was 6-11 mm short there
    # once the task ran at its slower speed)
    cbf_exit_speed: float = 0.5  # m/s: ... but never faster than this
    cbf_activate: float = 0.1  # m: rows only for points this close to a zone
    cbf_margin: float = 0.005  # m added to each zone on the robot side
    posture_gain: float = 0.02
    max_joint_step: float = 0.002  # rad per tick (2 rad/s): the IK never jumps
    max_tcp_step: float = 0.001  # m per tick (1 m/s): the IK's position error, at most. A
    # path runs at <= 0.6 m/s; a reference the CBF holds away from its path (a Yield's zone
    # still over the path) would otherwise ask for one huge step, whose per-tick clip left
    # the barrier (a 2 m/s spike back into the zone)
    # The arm's own body, kept out of by the control points whatever path comes: capsules
    # (ax, ay, az, bx, by, bz, radius) in the robot's base frame, always in the CBF. A path
    # is the daemon's; the robot side must still never drive its hand into its own base (a
    # real FR3 stops on its self-collision reflex; franky-sim lets the hand press into the
    # base, which reads as a lasting push, docs/franka.md). Empty: no such zone.
    self_capsules: tuple[tuple[float, ...], ...] = ()
    reach: float = 1.2  # m: no control point is farther than this from any joint's axis, so
    # a joint step dq moves none of them more than reach * sum|dq| (FR3 and Panda: <= 1.16)
    capsule_every: int = 5  # ticks: near a capsule its barrier rows are rebuilt this often and
    # reused in between (the points move <= 3 mm in 5 ms; a rebuild costs five forward
    # kinematics and a Jacobian per near point, on the Franka driver's 1 kHz Python loop)

    def validate(self, where: str = "executor") -> None:
        if self.capsule_every < 1:
            raise TaticError(f"config: {where}.capsule_every must be >= 1")
        for i, c in enumerate(self.self_capsules):
            if len(c) != 7 or not c[6] > 0:
                raise TaticError(f"config: {where}.self_capsules[{i}] needs ax, ay, az, bx, "
                                 "by, bz, radius > 0")


class Kinematics(Protocol):
    """The arm as the executor sees it. `forward(q)` sets the pose that the other readers use.

    lo, hi: joint limits the reference stays inside (with the robot's margin already applied);
    rest: the posture the null space is pulled to; radii: one radius per control point (m).
    """

    lo: Array
    hi: Array
    rest: Array
    radii: tuple[float, ...]

    def fk(self, q: Array) -> tuple[Array, Array]:
        """TCP position (3,) and rotation (3, 3) in the world at q."""
        ...

    def forward(self, q: Array) -> None:
        """Set the pose q for tcp(), tcp_jacobian(), points() and point_jacobian()."""
        ...

    def tcp(self) -> tuple[Array, Array]:
        ...

    def tcp_jacobian(self) -> Array:
        """(6, n): linear rows then angular rows, world frame."""
        ...

    def points(self) -> Array:
        """(m, 3) world positions of the control points."""
        ...

    def point_jacobian(self, i: int) -> Array:
        """(3, n) translational Jacobian of control point i."""
        ...


def quat_to_mat(q: Array) -> Array:
    """Quaternion (w, x, y, z) -> rotation matrix (MuJoCo's conversion, as the simulator's)."""
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, float))
    return m.reshape(3, 3)


def mat_to_quat(r: Array) -> Array:
    """Rotation matrix -> unit quaternion (w, x, y, z)."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r, float).reshape(-1))
    return q


class Executor:
    def __init__(self, kin: Kinematics, q0: Array, dt: float, cfg: ExecutorConfig) -> None:
        self.kin = kin
        self.dt = dt
        self.cfg = cfg
        self.lo = np.asarray(kin.lo, float)
        self.hi = np.asarray(kin.hi, float)
        self.n = self.lo.size
        self._eye_n = np.eye(self.n)
        self.q_ref = np.asarray(q0, float).copy()
        self.qd_ref = np.zeros(self.n)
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
        # (a, b - a, 1 / |b - a|^2, radius) of each capsule of the arm's own body.
        self.capsules = [(np.asarray(c[:3], float), np.subtract(c[3:6], c[:3]),
                          1.0 / max(float(np.sum(np.subtract(c[3:6], c[:3]) ** 2)), 1e-12),
                          float(c[6])) for c in cfg.self_capsules]
        self._radii = np.asarray(kin.radii, float)
        # How far the control points may still move before a capsule can come within
        # cbf_activate of them: the capsules are checked again only then (the check costs
        # five forward kinematics per tick on the Franka driver's Python loop).
        self._cap_slack = -1.0
        self._cap_rows: tuple[Array, Array] | None = None  # the capsules' rows, while near
        self._cap_age = 0
        kin.forward(self.q_ref)
        pts0 = kin.points()
        self._same_as_earlier = {i for i in range(len(pts0)) for j in range(i)
                                 if self._radii[i] == self._radii[j]
                                 and np.array_equal(pts0[i], pts0[j])}

    def fk(self, q: Array) -> tuple[Array, Array]:
        return self.kin.fk(q)

    # ------------------------------------------------------------------ commands
    def set_path(self, msg: dict[str, Any]) -> None:
        """A parsed `path` command (tatic.protocol.wire.parse_command)."""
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

    def apply(self, msg: dict[str, Any]) -> None:
        """One parsed command of any kind (heartbeats change nothing here)."""
        kind = msg["kind"]
        if kind == "path":
            self.set_path(msg)
        elif kind == "speed":
            self.speed_cmd = float(msg["scale"])
        elif kind == "hold":
            self.hold = True
        elif kind == "resume":
            self.hold = False

    def moving(self) -> bool:
        return self.sigma < 1.0 - 1e-9

    def holding(self) -> bool:
        """Held (by command or watchdog) and already at a standstill."""
        return (self.hold or self.watchdog) and self.speed <= 0.0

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
        if self.holding():
            # Held at a standstill, the reference stays exactly where it stopped, whatever
            # path arrives meanwhile. A path re-read at the kept progress (a restarted daemon's
            # first segment, a rogue or buggy sender) would otherwise drive the IK toward it
            # at up to `max_tcp_step` per tick while the arm is said to be held; and the null
            # space's posture pull would keep moving the elbow. The path applies on resume.
            self.qd_ref = np.zeros(self.n)
            self.v_ref = np.zeros(3)
            return
        x_des = np.array([np.interp(self.sigma, self.sig, self.p[:, i]) for i in range(3)])
        self._ik(x_des)
        x_new, _ = self.fk(self.q_ref)
        self.v_ref = (x_new - self.x_ref) / self.dt
        self.x_ref = x_new
        self.x_des = x_des

    def _ik(self, x_des: Array) -> None:
        kin = self.kin
        q = self.q_ref
        kin.forward(q)
        pc, rc = kin.tcp()
        # Sum over the three axes of cross(rc[:, i], r_des[:, i]), written out: the same
        # products and sums as np.cross, in the same order (bit-identical), at a fraction of
        # its cost (three np.cross calls were 0.2 ms of a 0.3 ms tick in the Franka driver,
        # which runs this at 1 kHz in Python).
        a, b = rc, self.r_des
        cr = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                       a[0] * b[1] - a[1] * b[0]])
        e_rot = 0.5 * (cr[:, 0] + cr[:, 1] + cr[:, 2])
        e_pos = x_des - pc
        n_pos = float(np.linalg.norm(e_pos))
        if n_pos > self.cfg.max_tcp_step:
            e_pos *= self.cfg.max_tcp_step / n_pos
        e = np.concatenate([e_pos, e_rot])
        j = kin.tcp_jacobian()
        dq = self._dls(j, e, self.cfg.posture_gain * (kin.rest - q), q)
        cap = self._capsule_rows() if self.capsules else None
        if self.zones or cap is not None:
            dq = self._cbf(dq, cap)
        self._cap_age += 1
        # Scaled, not clipped per joint: a clip turns the step and can undo the barrier; a
        # uniform scale keeps its direction (outside a zone, a shorter step stays outside).
        peak = float(np.max(np.abs(dq)))
        if peak > self.cfg.max_joint_step:
            dq *= self.cfg.max_joint_step / peak
        q_new = np.clip(q + dq, self.lo, self.hi)
        if self.capsules:
            self._cap_slack -= self.cfg.reach * float(np.abs(q_new - q).sum())
        self.qd_ref = (q_new - q) / self.dt
        self.q_ref = q_new

    def _dls(self, j: Array, e: Array, posture: Array, q: Array) -> Array:
        """Damped least squares with the null space pulled to `posture`, and joint limits
        handled by saturation: a joint the step would carry past its limit is stopped at it
        and the task is solved again on the others (up to 3 rounds). A plain clip afterwards
        instead froze that joint's share of the motion, the reference fell behind its path
        (4 cm in 0.2 s on the default scenario's fifth segment) and the detector read the
        sudden deceleration as a push."""
        # The usual tick: no limit in reach, one solve on the whole arm (as fast as before).
        pinv = j.T @ np.linalg.inv(j @ j.T + 1e-4 * _EYE6)
        dq = pinv @ e + (self._eye_n - pinv @ j) @ posture
        q_new = q + dq
        hit = (q_new < self.lo) | (q_new > self.hi)
        free = np.ones(self.n, bool)
        for _ in range(2):
            if not np.any(hit):
                break
            dq[hit] = np.clip(q_new[hit], self.lo[hit], self.hi[hit]) - q[hit]
            free &= ~hit
            if free.sum() < 6:
                break
            jf = j[:, free]
            pinv = jf.T @ np.linalg.inv(jf @ jf.T + 1e-4 * _EYE6)
            dq[free] = (pinv @ (e - j[:, ~free] @ dq[~free])
                        + (np.eye(jf.shape[1]) - pinv @ jf) @ posture[free])
            q_new = q + dq
            hit = free & ((q_new < self.lo) | (q_new > self.hi))
        return dq

    def control_points(self) -> Array:
        """World positions of the control points at the pose of the last forward() (m, 3)."""
        return self.kin.points()

    def _row(self, pts: Array, jac: Array, i: int, centre: Array,
             radius: float) -> tuple[Array, Array]:
        c = self.cfg
        return barrier_rows(pts[i:i + 1], jac[None, :, :], centre, radius, c.cbf_gamma,
                            c.cbf_activate, c.cbf_recover, c.cbf_exit_speed * self.dt)

    def _cbf(self, dq: Array, cap: tuple[Array, Array] | None) -> Array:
        kin = self.kin
        rows_a, rows_b = [], []
        if self.zones:
            pts = kin.points()
            m = self.cfg.cbf_margin
            for centre, radius in self.zones:
                for i, r in enumerate(kin.radii):
                    h = float(np.linalg.norm(pts[i] - centre)) - (radius + r + m)
                    if h >= self.cfg.cbf_activate:
                        continue
                    a, bb = self._row(pts, kin.point_jacobian(i), i, centre, radius + r + m)
                    rows_a.append(a)
                    rows_b.append(bb)
        if cap is not None:
            rows_a.append(cap[0])
            rows_b.append(cap[1])
        if not rows_a:
            return dq
        return filter_step(dq, np.vstack(rows_a), np.concatenate(rows_b))

    def _capsule_rows(self) -> tuple[Array, Array] | None:
        """The barrier rows of the arm's own capsules at the pose of the last forward():
        rebuilt every `capsule_every` ticks while a control point is within cbf_activate of
        one and reused in between; none while all are clear, and the capsules are not looked
        at again until the points may have moved that far (`reach`)."""
        c = self.cfg
        if self._cap_slack > 0.0:
            return None
        if self._cap_rows is not None and self._cap_age < c.capsule_every:
            return self._cap_rows
        kin = self.kin
        pts = kin.points()
        rows_a, rows_b = [], []
        slack = np.inf
        # For each control point, the ball at the capsule's axis point nearest to it has the
        # capsule's distance and outward normal there, so one barrier law serves both.
        for a, ab, inv, radius in self.capsules:
            s = np.clip((pts - a) @ ab * inv, 0.0, 1.0)
            near = a + s[:, None] * ab
            reach = radius + self._radii + c.cbf_margin
            h = np.linalg.norm(pts - near, axis=1) - reach
            for i in np.flatnonzero(h < c.cbf_activate).tolist():
                # Two control points on one spot (the FR3's Joint5 and Joint6 frames share
                # their origin) would give the same row twice: once is the same constraint.
                if i in self._same_as_earlier:
                    continue
                ra, rb = self._row(pts, kin.point_jacobian(i), i, near[i], float(reach[i]))
                rows_a.append(ra)
                rows_b.append(rb)
            slack = min(slack, float(h.min()) - c.cbf_activate)
        self._cap_slack = slack
        self._cap_age = 0
        self._cap_rows = (np.vstack(rows_a), np.concatenate(rows_b)) if rows_a else None
        return self._cap_rows
