"""A plain franky-sim server (the FR3 in MuJoCo behind the libfranka protocol) as a test process.

Run as `python tests/franky_server.py`: it binds the first free loopback address (127.0.0.1,
127.0.0.2, ...; libfranka's port is fixed), prints `READY <ip>` and serves at 1 kHz (paced to
the wall clock, slower when the machine is busy) until killed. Nobody touches this arm: the
driver's own tests (tests/test_franka_driver.py) run on it. The arm with the benchmark's
simulated person on it is `tatic sim --franky-sim` (tatic.sim.robot.franky_world,
tests/test_franka_e2e.py).

SIGUSR1 makes the arm's collision reflex fire, as a real FR3's does and franky-sim does not
model: the running motion is aborted with libfranka's "reflex" status, and from then on the
robot state reports reflex mode with the `joint_reflex` error set (current and last motion),
until the process ends (a person would clear it in Desk). Prints `REFLEX` when it fired.
"""

from __future__ import annotations

import signal
import sys
import threading

import franky_sim
from franky_sim.franka_robot_protocol import MoveStatus, RobotCommand, RobotMode
from franky_sim.franka_server import BaseCommand
from franky_sim.mujoco_simulator import MujocoSimulator
from franky_sim.simulation_server import LocalHostnames

# libfranka's franka::Errors, in its order: index 6 is joint_reflex (a joint torque above the
# upper collision threshold). Checked through the client: franky's RobotState.current_errors.
N_ERRORS = 41
JOINT_REFLEX = 6


def fire_reflex(rs) -> None:
    """Abort the motion of robot server `rs` as the arm's reflex does (franky-sim 1.0.x)."""
    errors = tuple(i == JOINT_REFLEX for i in range(N_ERRORS))

    def state_bytes() -> bytes:
        # On the wire: `errors` (libfranka's current_errors) and `reflex_reason` (its
        # last_motion_errors).
        return rs.robot_state.replace(robot_mode=RobotMode.kReflex, errors=errors,
                                      reflex_reason=errors).pack_state()

    rs._get_state_bytes = state_bytes
    motion = rs.current_motion_id
    if motion:
        BaseCommand.send_response(rs._tcp_socket, RobotCommand.kMove, motion,
                                  MoveStatus.kReflexAborted)
    rs.stop_motion(send_preemption_signal=False)
    rs.reset_current_motion_id()


def main() -> None:
    reflex = threading.Event()
    signal.signal(signal.SIGUSR1, lambda *_: reflex.set())
    with MujocoSimulator() as sim:
        sim.add_robot()
        with franky_sim.SimulationServer(sim, hostname_candidates=LocalHostnames()) as server:
            host = server.robot_servers[0].hostname
            print(f"READY {host}", flush=True)
            fired = False
            while True:
                server.run_once(True)
                if reflex.is_set() and not fired:
                    fire_reflex(server.robot_servers[0])
                    fired = True
                    print("REFLEX", flush=True)


if __name__ == "__main__":
    sys.exit(main())
