"""A deterministic 1 kHz state stream for the pipeline and daemon benchmarks: no simulator.

The Panda at rest in its home pose (the daemon tests' robot, tests/wire_robot.py) with pushes
from the tatic_core dynamics: each cycle is 0.5 s at rest, a 0.8 s push of 20 N on a link
(M qdd + h = tau + J^T f at rest, so tau = g(q) - J^T f), then 0.7 s at rest. The link and
the push direction change from cycle to cycle. 100 semantic steps per cycle, 40 of them in
contact: the estimator's free and in-contact paths, the features, the intent engine's episode
and the commit rule all run, in the proportions of a correction every two seconds.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from tatic.protocol import wire

Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
STRIDE = 20  # samples per semantic step (the shipped feature spec's semantic_stride)
CYCLE, PUSH_ON, PUSH_OFF = 2000, 500, 1300  # samples
LINKS = (5, 4, 3, 6)
TASK = Path(__file__).resolve().parent / "task.json"
DIRS = np.array([[0.0, 20.0, 0.0], [20.0, 0.0, 0.0], [0.0, -20.0, 0.0], [0.0, 0.0, -20.0]])


def records(cycles: int, flags: int = wire.FLAG_LOCKSTEP) -> np.ndarray:
    """`cycles` x 2 s of state records (tatic.state/1), seq from 0, stamps from 0."""
    import tatic_core as tc
    from tatic import models

    robot = tc.Robot.from_urdf(models.urdf_path("panda"))
    tau0 = robot.gravity_torque(Q0)
    n = cycles * CYCLE
    rec = wire.empty_states(n)
    rec["seq"] = np.arange(n)
    rec["stamp"] = 1e-3 * np.arange(n)
    rec["flags"] = flags
    rec["q"] = Q0
    rec["tau"] = tau0
    rec["x_ref"] = [0.3, -0.4, 0.15]
    rec["p_ee"] = [0.3, -0.4, 0.15]
    rec["quat_ee"] = [0.0, 1.0, 0.0, 0.0]
    for c in range(cycles):
        link, f = LINKS[c % len(LINKS)], DIRS[c % len(DIRS)]
        jac = robot.point_jacobian(Q0, link, [0.0, 0.0, 0.0])
        rec["tau"][c * CYCLE + PUSH_ON:c * CYCLE + PUSH_OFF] = tau0 - jac.T @ f
    return rec


def in_contact(step: int) -> bool:
    """Whether semantic step `step` (0-based) ends inside a push (the ground truth)."""
    k = (step * STRIDE + STRIDE - 1) % CYCLE
    return PUSH_ON <= k < PUSH_OFF


def task_message() -> dict[str, Any]:
    """The bench's task (tatic.task/1): the default scenario's task when this bench was
    written, pinned in bench/task.json so that a scenario change does not change the
    benchmark's workload between commits (and the bench needs no simulator)."""
    msg: dict[str, Any] = json.loads(TASK.read_text())
    return msg
