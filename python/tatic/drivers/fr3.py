"""The Franka FR3 as the executor sees it: the robot's own kinematic model (libfranka, via franky).

The robot serves its model (libfranka fetches it at connect), so forward kinematics and
Jacobians here are the same ones that compute the measured TCP pose `O_T_EE` in the robot
state: the path the executor follows and the pose the driver reports can never disagree.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

# FR3 joint limits [rad] (Franka's "Robot and interface specifications", FR3).
FR3_Q_MIN = np.array([-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])
FR3_Q_MAX = np.array([2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])
# The posture the IK's null space is pulled to (Franka's "ready" pose).
FR3_READY_Q = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
LIMIT_MARGIN = 0.05  # rad kept from each limit by the reference, as in tatic sim

# The FR3's own base and shoulder as a capsule the control points keep out of (the executor's
# self_capsules: x, y, z of both ends, radius; m, base frame). franky-sim's collision meshes
# (Franka's): link0 reaches 0.156 m from the axis at the floor, link1's joint-2 housing 0.13 m
# at z 0.25-0.39. The radius adds what the control points' own radii leave out of the hand:
# it is 0.2 m wide, and its edge sits 0.104 m from the flange point (radius 0.06), so the
# flange point keeps 0.13 + 0.104 + the barrier margin from the axis.
FR3_BODY_CAPSULES = ((0.0, 0.0, 0.0, 0.0, 0.0, 0.333, 0.17),)

# Control points kept out of keep-out zones: (libfranka frame name, radius of the arm there).
# libfranka's frame JointK sits on joint K's axis, i.e. on link K; EndEffector is the TCP.
CONTROL_POINTS = (("EndEffector", 0.02), ("Flange", 0.06), ("Joint7", 0.05),
                  ("Joint6", 0.06), ("Joint5", 0.06))


class FrankyKinematics:
    """tatic.drivers.executor.Kinematics on a franky Model (the connected robot's own).

    f_t_ee, ee_t_k: the end-effector and stiffness frames as the robot state reports them
    (set in Desk for the mounted hand), so the TCP here is the state's O_T_EE.
    """

    def __init__(self, model: Any, f_t_ee: Any, ee_t_k: Any, frames: Any,
                 rest: Array = FR3_READY_Q) -> None:
        self.model = model
        self.f_t_ee = f_t_ee
        self.ee_t_k = ee_t_k
        self.lo = FR3_Q_MIN + LIMIT_MARGIN
        self.hi = FR3_Q_MAX - LIMIT_MARGIN
        self.rest = np.asarray(rest, float)
        self.frames = [getattr(frames, name) for name, _ in CONTROL_POINTS]
        self.radii = tuple(r for _, r in CONTROL_POINTS)
        self._q = np.zeros(7)
        self._tcp_frame = frames.EndEffector

    def _pose(self, frame: Any, q: Array) -> Array:
        return np.asarray(self.model.pose(frame, q, self.f_t_ee, self.ee_t_k).matrix)

    def fk(self, q: Array) -> tuple[Array, Array]:
        t = self._pose(self._tcp_frame, np.asarray(q, float))
        return t[:3, 3].copy(), t[:3, :3].copy()

    def forward(self, q: Array) -> None:
        self._q = np.asarray(q, float).copy()

    def tcp(self) -> tuple[Array, Array]:
        return self.fk(self._q)

    def tcp_jacobian(self) -> Array:
        # zero_jacobian: base-frame [linear; angular] rows, the executor's convention.
        return np.asarray(self.model.zero_jacobian(self._tcp_frame, self._q, self.f_t_ee,
                                                   self.ee_t_k))

    def points(self) -> Array:
        return np.array([self._pose(f, self._q)[:3, 3] for f in self.frames])

    def point_jacobian(self, i: int) -> Array:
        return np.asarray(self.model.zero_jacobian(self.frames[i], self._q, self.f_t_ee,
                                                   self.ee_t_k))[:3]
