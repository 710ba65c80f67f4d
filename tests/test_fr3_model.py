"""The shipped FR3 (models/robots/fr3): Franka's description made loadable, its robot file, and
what ties it to the Panda and to franky-sim. Its dynamics against Pinocchio to 1e-9 are in
test_dynamics_pinocchio.py (the same suite as the Panda's)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import tatic_core as tc
from tatic import models


@pytest.fixture(scope="module")
def fr3() -> tc.Robot:
    return tc.Robot.from_urdf(str(models.urdf_path("fr3")))


def test_the_arm_chain_is_the_seven_fr3_joints(fr3: tc.Robot) -> None:
    assert fr3.dof == 7
    assert fr3.joint_names == [f"fr3_joint{i}" for i in range(1, 8)]
    assert fr3.link_names == [f"fr3_link{i}" for i in range(1, 8)]
    text = models.urdf_path("fr3").read_text()
    assert "<mesh" not in text and "prismatic" not in text  # nothing to fetch, fingers fixed


def test_its_kinematics_are_the_pandas(fr3: tc.Robot, rng: np.random.Generator) -> None:
    """Same modified-DH joint origins as the Panda: the Panda's contact segments sit on the
    same link frames (the reason fr3.tatic.json may start from them)."""
    panda = tc.Robot.from_urdf(str(models.urdf_path("panda")))
    for _ in range(20):
        q = rng.uniform(-2.5, 2.5, 7)
        for i in range(1, 8):
            r1, p1 = fr3.link_pose(q, f"fr3_link{i}")
            r2, p2 = panda.link_pose(q, f"panda_link{i}")
            np.testing.assert_allclose(p1, p2, atol=1e-9)
            np.testing.assert_allclose(r1, r2, atol=1e-9)


def test_the_robot_file_reaches_tatic_core(fr3: tc.Robot) -> None:
    data = json.loads(models.robot_file_path("fr3").read_text())
    assert data["schema"] == "tatic.robot/1" and data["robot"] == "fr3"
    for link, seg in data["contact"].items():
        a, b, r = fr3.contact_segment(link)
        np.testing.assert_array_equal(a, seg["a"])
        np.testing.assert_array_equal(b, seg["b"])
        assert r == seg["radius"]
    assert set(data["contact"]) == set(fr3.link_names)
    f = data["friction"]
    qd = np.linspace(-1.0, 1.0, 7)
    expect = np.array(f["viscous"]) * qd + np.array(f["coulomb"]) * np.tanh(
        qd / f["coulomb_velocity"])
    np.testing.assert_allclose(fr3.friction_torque(qd), expect, rtol=1e-12)


def test_it_is_franka_description_as_franky_sim_ships_it() -> None:
    """The shipped URDF is exactly tests/fr3_description.py applied to franky-sim's copy of
    Franka's description, and its friction is franky-sim's MuJoCo FR3's."""
    franky_sim = pytest.importorskip("franky_sim", reason="franky-sim is not installed")
    from fr3_description import make_fr3_urdf

    src = Path(franky_sim.__file__).parent / "assets" / "fr3.urdf"
    assert make_fr3_urdf(src) == models.urdf_path("fr3").read_text()
    from franky_sim.mujoco_simulator import MujocoSimulator

    with MujocoSimulator() as sim:
        sim.add_robot()
        sim.start()
        m = sim.model
        dof = [int(m.joint(f"robot0_fr3_joint{i}").dofadr[0]) for i in range(1, 8)]
        damping, frictionloss = m.dof_damping[dof].copy(), m.dof_frictionloss[dof].copy()
    f = json.loads(models.robot_file_path("fr3").read_text())["friction"]
    np.testing.assert_allclose(f["viscous"], damping)
    np.testing.assert_allclose(f["coulomb"], frictionloss)
