"""A franky-sim server (the FR3 in MuJoCo behind the libfranka protocol) as a test process.

Run as `python tests/franky_server.py [--pushes]`: it binds the first free loopback address
(127.0.0.1, 127.0.0.2, ...; libfranka's port is fixed), prints `READY <ip>` and serves at
1 kHz (paced to the wall clock, slower when the machine is busy) until killed.

With `--pushes` it reads lines `PUSH BODY FX FY FZ SECONDS` on stdin and applies that force
(N, world frame, at the body's centre of mass; BODY a MuJoCo body without the `robot0_`
prefix, e.g. `hand`, `fr3_link5`) for SECONDS of simulated time, through MuJoCo's
`xfrc_applied`: an external force on the simulated arm that the driver only sees through
the measured joint state, as a real push. It prints `PUSHED <sim time>` when it starts.
It then also reports tau_J as a link-side sensor would (`link_side_torques`):
without the motors' reflected inertia and the joint friction.
"""

from __future__ import annotations

import sys
import threading
from dataclasses import replace

import franky_sim
import mujoco
import numpy as np
from franky_sim.base_simulator import InnerRobotState
from franky_sim.mujoco_simulator import MujocoSimulator
from franky_sim.simulation_server import LocalHostnames


class PushingSimulator(MujocoSimulator):
    """franky-sim's MuJoCo simulator with an external force applied between steps."""

    def __init__(self) -> None:
        super().__init__()
        self._lock = threading.Lock()
        self._pending: tuple[str, np.ndarray, float] | None = None
        self._active: tuple[int, np.ndarray, float] | None = None  # body, force, end time

    def push(self, body: str, force: np.ndarray, seconds: float) -> None:
        with self._lock:
            self._pending = (body, force, seconds)

    def _step(self) -> None:
        m, d = self._mj_model, self._mj_data
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is not None:
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"robot0_{pending[0]}")
            if bid < 0:
                print(f"ERROR no body {pending[0]}", flush=True)
            else:
                self._active = (bid, pending[1], d.time + pending[2])
                print(f"PUSHED {d.time:.3f}", flush=True)
        if self._active is not None:
            bid, force, end = self._active
            if d.time >= end:
                d.xfrc_applied[bid, :] = 0.0
                self._active = None
            else:
                d.xfrc_applied[bid, :3] = force
        super()._step()


def link_side_torques(robot) -> None:
    """Make franky-sim's tau_J what an FR3's link-side torque sensors measure. franky-sim
    reports the torque it applies (the motor side), but its MuJoCo joints carry what sits
    between the motor and a link-side sensor, which that sensor does not see:
    - the motors' reflected inertia (armature, 0.07-0.2 kg m^2), which the arm's own dynamics
      model (and tatic's, from franka_description) does not hold: without it, every joint
      acceleration reads as an external torque of armature x qdd;
    - the joint friction (damping and frictionloss, up to 1.14 N m). Its static part cannot be
      modelled from qd: while a joint sticks (a slow start, a reversal) the torque the
      controller builds up against it, up to the breakaway torque, read as an external
      torque. At start-up the daemon's first segment creeps for 0.4 s; joints 1 and 3 stuck,
      eta_bar rose to 7.6 (the shipped threshold is 5.5) and the daemon committed a phantom
      Guide on fr3_link3 (docs/franka.md). The estimator then models no joint friction."""
    orig = robot._get_state

    def state() -> InnerRobotState:
        st = orig()
        d, m = robot.data, robot.model
        if d is None:
            return st
        dofs = np.asarray(robot._dof_addrs)
        # Friction as MuJoCo applied it in the last step: frictionloss is a constraint force
        # on its own dof (one row per dof, unit Jacobian), damping a passive force.
        rows = np.flatnonzero(d.efc_type[:d.nefc] == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)
        friction = np.zeros(m.nv)
        np.add.at(friction, d.efc_id[rows], d.efc_force[rows])
        friction -= m.dof_damping * d.qvel
        tau = (np.asarray(st.tau_j) - m.dof_armature[dofs] * d.qacc[dofs]
               + friction[dofs])
        return replace(st, tau_j=tuple(float(t) for t in tau))

    robot._get_state = state


def _read_pushes(sim: PushingSimulator) -> None:
    for line in sys.stdin:
        parts = line.split()
        if len(parts) == 6 and parts[0] == "PUSH":
            sim.push(parts[1], np.array([float(x) for x in parts[2:5]]), float(parts[5]))


def main() -> None:
    with PushingSimulator() as sim:
        sim.add_robot()
        if "--pushes" in sys.argv[1:]:
            link_side_torques(sim._robots[0])
            threading.Thread(target=_read_pushes, args=(sim,), daemon=True).start()
        with franky_sim.SimulationServer(sim, hostname_candidates=LocalHostnames()) as server:
            host = server.robot_servers[0].hostname
            print(f"READY {host}", flush=True)
            server.run_forever()


if __name__ == "__main__":
    sys.exit(main())
