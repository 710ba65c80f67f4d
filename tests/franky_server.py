"""A plain franky-sim server (the FR3 in MuJoCo behind the libfranka protocol) as a test process.

Run as `python tests/franky_server.py`: it binds the first free loopback address (127.0.0.1,
127.0.0.2, ...; libfranka's port is fixed), prints `READY <ip>` and serves at 1 kHz (paced to
the wall clock, slower when the machine is busy) until killed. Nobody touches this arm: the
driver's own tests (tests/test_franka_driver.py) run on it. The arm with the benchmark's
simulated person on it is `tatic sim --franky-sim` (tatic.sim.robot.franky_world,
tests/test_franka_e2e.py).
"""

from __future__ import annotations

import sys

import franky_sim
from franky_sim.mujoco_simulator import MujocoSimulator
from franky_sim.simulation_server import LocalHostnames


def main() -> None:
    with MujocoSimulator() as sim:
        sim.add_robot()
        with franky_sim.SimulationServer(sim, hostname_candidates=LocalHostnames()) as server:
            host = server.robot_servers[0].hostname
            print(f"READY {host}", flush=True)
            server.run_forever()


if __name__ == "__main__":
    sys.exit(main())
