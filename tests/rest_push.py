"""Lockstep tatic.state/1 of an arm at rest with a scripted push: one helper for the daemon
tests that feed a real estimator through `Daemon._message`."""

from __future__ import annotations

import numpy as np

from tatic.protocol import wire
from tatic.protocol.wire import FLAG_LOCKSTEP

Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def rest_push_stream(robot, forces: list[np.ndarray], link: int,
                     point: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> list[bytes]:
    """One message of 20 samples per semantic step; `forces[k]` (world, N) acts at `point` on
    `link` during step k (M qdd + h = tau + J^T f, so tau_meas = g - J^T f at rest)."""
    tau0 = robot.gravity_torque(Q0)
    jt = robot.point_jacobian(Q0, link, list(point)).T
    out = []
    for k, f in enumerate(forces):
        rec = wire.empty_states(20)
        rec["seq"] = 20 * k + np.arange(20)
        rec["stamp"] = 1e-3 * rec["seq"]
        rec["flags"] = FLAG_LOCKSTEP
        rec["q"] = Q0
        rec["tau"] = tau0 - jt @ np.asarray(f, float)
        rec["x_ref"] = [0.3, -0.4, 0.15]
        rec["quat_ee"] = [0.0, 1.0, 0.0, 0.0]
        out.append(wire.encode_state(rec))
    return out


def pulse(n: int, on: int, off: int, f: np.ndarray) -> list[np.ndarray]:
    """`f` during semantic steps [on, off) of n, zero otherwise."""
    z = np.zeros(3)
    return [np.asarray(f, float) if on <= k < off else z for k in range(n)]
