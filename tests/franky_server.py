"""A franky-sim server (the FR3 in MuJoCo behind the libfranka protocol) as a test process.

Run as `python tests/franky_server.py [--pushes]`: it binds the first free loopback address
(127.0.0.1, 127.0.0.2, ...; libfranka's port is fixed), prints `READY <ip>` and serves at
1 kHz (paced to the wall clock, slower when the machine is busy) until killed.

With `--pushes` it reads lines `PUSH BODY FX FY FZ SECONDS` on stdin and applies that force
(N, world frame, at the body's centre of mass; BODY a MuJoCo body without the `robot0_`
prefix, e.g. `hand`, `fr3_link5`) for SECONDS of simulated time, through MuJoCo's
`xfrc_applied`: an external force on the simulated arm that the driver only sees through
the measured joint state, as a real push. It prints `PUSHED <sim time>` when it starts.
It then also reports tau_J as a link-side sensor would (`link_side_torques`).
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
    reports the torque it applies, but its MuJoCo joints carry the motors' reflected inertia
    (armature, 0.07-0.2 kg m^2), which a link-side sensor does not see and the arm's own
    dynamics model (and tatic's, from franka_description) does not hold: without this, every
    joint acceleration reads as an external torque of armature x qdd."""
    orig = robot._get_state

    def state() -> InnerRobotState:
        st = orig()
        if robot.data is None:
            return st
        dofs = robot._dof_addrs
        tau = np.asarray(st.tau_j) - robot.model.dof_armature[dofs] * robot.data.qacc[dofs]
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
