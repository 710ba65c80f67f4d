"""The daemon's own task runs the arm at speeds the shipped model was trained on.

The benchmark's reference trajectories reach 0.04-0.17 m/s where the person pushes (the
generator's `[trajectory]` draw: mean speed 0.10-0.18 m/s, but at least 3.5 s per motion over
short paths). The daemon's default task ran its long segments at a mean of 0.14 m/s, 0.26 m/s
at the min-jerk peak: the closed loop's Stops were then pushed against an arm at 0.245 m/s,
faster than any training episode, and the TCN read 10 of 14 as Slow (the rule engine, which
thresholds force alone, 2 of 14). A model is only as good as the states it was trained in:
this keeps the shipped task inside them.
"""

from __future__ import annotations

import numpy as np
import pytest

from tatic.adapt.path import arc_path
from tatic.daemon.config import load_config as load_daemon_config
from tatic.sim.config import load_config
from tatic.sim.dataset import _worker_state, make_trajectory
from tatic.sim.robot.scenario import load_scenario


@pytest.fixture(scope="module")
def data_peaks() -> np.ndarray:
    cfg = load_config()
    scene, _ = _worker_state(cfg, "id")
    peaks = []
    for t in range(40):
        _, ref = make_trajectory(cfg, scene, "id", t)
        a, b = ref.motion
        peaks.append(float(np.linalg.norm(ref.v_ref[a:b], axis=1).max()))
    return np.asarray(peaks)


def test_the_default_task_runs_no_faster_than_the_training_trajectories(data_peaks) -> None:
    adapt = load_daemon_config().adapt
    sc = load_scenario()
    comps = [np.asarray(c["position"], float) for c in sc.task["components"]]
    lift = np.array([0.0, 0.0, adapt.hover_height])
    quat = np.array([0.0, 1.0, 0.0, 0.0])
    task_peaks = []
    for p0, p1 in zip(comps[:-1], comps[1:], strict=True):
        path = arc_path(0, p0 + lift, p1 + lift, quat, 0, adapt)
        t = path.times
        x = path.executed
        v = np.linalg.norm(np.diff(x, axis=0), axis=1) / np.maximum(np.diff(t), 1e-9)
        task_peaks.append(float(v.max()))
    # Every segment of the task peaks below what 95 % of the training trajectories reach.
    assert max(task_peaks) <= np.percentile(data_peaks, 95), (task_peaks,
                                                                np.percentile(data_peaks, 95))
