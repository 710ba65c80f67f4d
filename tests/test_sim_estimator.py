"""The generated data against tatic_core's estimator: silent in free motion, fires on a push."""

from __future__ import annotations

import numpy as np
import pytest

from tatic.estimation import load_estimator_config
from tatic.sim.config import GeneratorConfig
from tatic.sim.dataset import make_trajectory
from tatic.sim.episode import measure, simulate
from tatic.sim.human import scripted_push
from tatic.sim.robot_files import default_urdf
from tatic.sim.scene import Scene, build_scene

tc = pytest.importorskip("tatic_core")

MAX_DELAY_S = 0.1  # 20 N with a 50 ms ramp: EWMA + N_on persistence must fire well within this


@pytest.fixture(scope="module")
def setup() -> tuple[GeneratorConfig, Scene, object]:
    cfg = GeneratorConfig()
    return cfg, build_scene(cfg), tc.Robot.from_urdf(str(default_urdf()))


@pytest.mark.parametrize("shipped", [False, True], ids=["defaults", "shipped-config"])
@pytest.mark.parametrize("traj", [0, 1, 2])
def test_detector_is_silent_in_free_motion(setup: tuple, traj: int, shipped: bool) -> None:
    cfg, scene, robot = setup
    _, ref = make_trajectory(cfg, scene, "id", traj)
    rec = simulate(scene, ref, None)
    m = measure(rec, cfg.sensors, cfg.robot.timestep, np.random.default_rng(traj))
    est_cfg = load_estimator_config(None) if shipped else {}
    out = tc.ContactEstimator(robot, est_cfg).process(m.q, m.qd, m.tau)
    assert not out["contact"].any()


@pytest.mark.parametrize("traj, link", [(0, 3), (1, 3), (0, 6), (1, 6)])
def test_push_fires_quickly_on_the_right_link(setup: tuple, traj: int, link: int) -> None:
    cfg, scene, robot = setup
    _, ref = make_trajectory(cfg, scene, "id", traj)
    k_on = ref.motion[0] + 700
    lateral = np.cross(ref.v_ref[k_on], [0.0, 0.0, 1.0])
    force = 20.0 * lateral / np.linalg.norm(lateral)
    plan = scripted_push(scene, ref, link, 0.5, force, k_on, 0.8, cfg.robot.timestep)
    rec = simulate(scene, ref, plan)
    m = measure(rec, cfg.sensors, cfg.robot.timestep, np.random.default_rng(1))
    # Eq. 5's threshold rule cannot see a lateral push on a link whose own joint axis the
    # force line nearly crosses (it reports the link before); the fit-based isolation can.
    out = tc.ContactEstimator(robot, {"isolation": "fit"}).process(m.q, m.qd, m.tau)
    assert not out["contact"][:k_on].any()
    fired = np.flatnonzero(out["contact"][k_on:plan.k_off])
    assert fired.size and fired[0] * cfg.robot.timestep < MAX_DELAY_S
    links = out["link"][k_on + fired[0]:plan.k_off]
    links = links[links >= 0]
    assert np.bincount(links, minlength=7).argmax() == link
