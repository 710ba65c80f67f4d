"""The simulated arm's executor: the runtime's (tatic.drivers.executor) on MuJoCo's kinematics.

There is one executor, in the runtime, shared with the real-arm drivers; this module only gives
it the simulated Panda (the scene's model, its `tcp` site, the control points kept out of
keep-out zones) and reads the same control points off the physical arm for the log.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from tatic.drivers.executor import Executor as _Executor
from tatic.drivers.executor import ExecutorConfig, quat_to_mat
from tatic.sim.robot_files import ARM_LINKS
from tatic.sim.scene import READY_Q, Scene

Array = NDArray[np.float64]
# Control points kept out of keep-out zones: (body name or "tcp", radius of the body there).
CONTROL_POINTS = (("tcp", 0.02), ("panda_hand", 0.06), ("panda_link7", 0.05),
                  ("panda_link6", 0.06), ("panda_link5", 0.06))

__all__ = ["CONTROL_POINTS", "Executor", "ExecutorConfig", "MujocoKinematics", "quat_to_mat"]


class MujocoKinematics:
    """tatic.drivers.executor.Kinematics on a private MjData of the scene's model."""

    def __init__(self, scene: Scene) -> None:
        self.m = scene.model
        self.d = mujoco.MjData(self.m)
        self.site = scene.tcp_site
        self.lo = self.m.jnt_range[:7, 0] + 0.05
        self.hi = self.m.jnt_range[:7, 1] - 0.05
        self.rest = READY_Q
        self.jp = np.zeros((3, self.m.nv))
        self.jr = np.zeros((3, self.m.nv))
        self.cp_body = [(-1 if n == "tcp" else self.m.body(n).id, r) for n, r in CONTROL_POINTS]
        self.radii = tuple(r for _, r in CONTROL_POINTS)

    def fk(self, q: Array) -> tuple[Array, Array]:
        self.d.qpos[:7] = q
        mujoco.mj_kinematics(self.m, self.d)
        return self.d.site_xpos[self.site].copy(), self.d.site_xmat[self.site].reshape(3, 3).copy()

    def forward(self, q: Array) -> None:
        self.d.qpos[:7] = q
        mujoco.mj_kinematics(self.m, self.d)
        mujoco.mj_comPos(self.m, self.d)

    def tcp(self) -> tuple[Array, Array]:
        return self.d.site_xpos[self.site], self.d.site_xmat[self.site].reshape(3, 3)

    def tcp_jacobian(self) -> Array:
        mujoco.mj_jacSite(self.m, self.d, self.jp, self.jr, self.site)
        return np.vstack([self.jp[:, :7], self.jr[:, :7]])

    def points(self) -> Array:
        return self.points_of(self.d)

    def points_of(self, d: mujoco.MjData) -> Array:
        return np.array([d.site_xpos[self.site] if b < 0 else d.xpos[b]
                         for b, _ in self.cp_body])

    def point_jacobian(self, i: int) -> Array:
        b = self.cp_body[i][0]
        jac = np.zeros((3, self.m.nv))
        if b < 0:
            mujoco.mj_jacSite(self.m, self.d, jac, None, self.site)
        else:
            mujoco.mj_jacBody(self.m, self.d, jac, None, b)
        return jac[:, :7]


class Executor(_Executor):
    """The runtime executor on the simulated Panda."""

    def __init__(self, scene: Scene, q0: Array, dt: float, cfg: ExecutorConfig) -> None:
        self.mj = MujocoKinematics(scene)
        super().__init__(self.mj, q0, dt, cfg)

    def control_points_of(self, d: mujoco.MjData) -> Array:
        """The control points on another MjData (the physical arm, for the log)."""
        return self.mj.points_of(d)


def link_names() -> tuple[str, ...]:
    return ARM_LINKS
