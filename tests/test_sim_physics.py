"""The simulated arm: compliant tracking, a push deflects it, sensors behave as documented."""

from __future__ import annotations

import numpy as np
import pytest

from tatic.sim import sensors
from tatic.sim.config import GeneratorConfig, SensorConfig
from tatic.sim.dataset import make_trajectory
from tatic.sim.episode import simulate
from tatic.sim.human import scripted_push
from tatic.sim.scene import Scene, build_scene
from tatic.sim.trajectory import Reference


@pytest.fixture(scope="module")
def world() -> tuple[GeneratorConfig, Scene, Reference]:
    cfg = GeneratorConfig()
    scene = build_scene(cfg)
    _, ref = make_trajectory(cfg, scene, "id", 0)
    return cfg, scene, ref


def test_scene_comes_from_the_shared_urdf(world: tuple[GeneratorConfig, Scene, Reference]) -> None:
    _, scene, _ = world
    m = scene.model
    assert m.opt.timestep == 0.001
    assert [m.joint(i).name for i in range(7)] == [f"panda_joint{i}" for i in range(1, 8)]
    assert m.nu == 14


def test_free_motion_tracks_the_reference(world: tuple[GeneratorConfig, Scene, Reference]
                                          ) -> None:
    _, scene, ref = world
    rec = simulate(scene, ref, None)
    err = np.linalg.norm(rec.ee_pos - ref.x_ref, axis=1)
    assert err.max() < 0.01  # compliant, but within a centimetre without a human
    assert np.all(rec.force == 0)


def test_guide_push_deflects_the_arm(world: tuple[GeneratorConfig, Scene, Reference]) -> None:
    _, scene, ref = world
    free = simulate(scene, ref, None)
    k_on = ref.motion[0] + 800
    lateral = np.cross(ref.v_ref[k_on], [0, 0, 1.0])
    f = 20.0 * lateral / np.linalg.norm(lateral)
    plan = scripted_push(scene, ref, 6, 0.5, f, k_on, 1.0, 0.001)
    rec = simulate(scene, ref, plan)
    dev = np.linalg.norm(rec.ee_pos - free.ee_pos, axis=1)
    assert dev[k_on + 600] > 0.01  # 20 N on the wrist moves the hand by centimetres
    assert dev[:k_on].max() < 1e-9
    np.testing.assert_allclose(rec.force[k_on + 500], f)
    assert np.isfinite(rec.point[k_on:plan.k_off]).all()


def test_torque_at_rest_is_gravity_plus_noise(world: tuple[GeneratorConfig, Scene, Reference]
                                              ) -> None:
    cfg, scene, ref = world
    rec = simulate(scene, ref, None)
    rng = np.random.default_rng(0)
    tau_m, bias = sensors.measure_torque(rec.tau[:300], cfg.sensors, rng)
    resid = tau_m - rec.tau[:300] - bias
    assert np.all(np.std(resid, axis=0) < 2 * np.asarray(cfg.sensors.torque_noise_std))
    assert np.abs(rec.tau[10, 1]) > 1.0  # shoulder holds the arm against gravity


def test_firmware_velocity_is_causal_and_quantized_position_is_exact() -> None:
    cfg = SensorConfig(encoder_noise_counts=0.0)
    t = np.arange(2000) * 1e-3
    q = np.tile(0.3 * np.sin(2 * np.pi * 0.5 * t)[:, None], (1, 7))
    qm = sensors.measure_position(q, cfg, np.random.default_rng(0))
    res = sensors.encoder_resolution(cfg)
    assert np.abs(qm - q).max() <= res / 2 + 1e-15
    qd = sensors.firmware_velocity(qm, cfg, 1e-3)
    true = 0.3 * 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * t)
    assert np.abs(qd[200:, 0] - true[200:]).max() < 0.01
    q2 = q.copy()
    q2[1500:] += 0.1
    qd2 = sensors.firmware_velocity(sensors.measure_position(q2, cfg, np.random.default_rng(0)),
                                    cfg, 1e-3)
    np.testing.assert_array_equal(qd2[:1500], qd[:1500])  # the future cannot leak back
