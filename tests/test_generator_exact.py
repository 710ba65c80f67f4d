"""The generator's fast paths compute the same bits as the plain formulations they replace.

A dataset is reproducible from its config and seed ("same config and seed -> identical
data"), and earlier splits were written with the plain code: each shortcut taken for speed
(MuJoCo's sensors instead of per-step copies, one mj_step for two half-steps, a vectorised
mat2Quat, scalar loops) must agree with it exactly, not within a tolerance. Each reference
below is written the plain way, independently of the code under test.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tatic import monitor
from tatic.sim import sensors
from tatic.sim.config import load_config
from tatic.sim.episode import mat2quat, simulate
from tatic.sim.human import scripted_push
from tatic.sim.scene import READY_Q, build_scene
from tatic.sim.trajectory import _EYE6, _EYE7, IKSolver


@pytest.fixture(scope="module")
def scene():
    return build_scene(load_config(None))


def _rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    mats = np.empty((n, 9))
    for k in range(n):
        mujoco.mju_quat2Mat(mats[k], q[k])
    return mats


def test_mat2quat_is_mujocos_bit_for_bit():
    rng = np.random.default_rng(3)
    mats = _rotations(20000, rng)
    # Off-orthonormal by rounding, as a simulated site_xmat is, and by more: the rescaling
    # branch of mju_normalize4 is taken then.
    noise = np.repeat([0.0, 1e-15, 1e-12, 1e-9], 5000)[:, None]
    mats = mats + noise * rng.standard_normal(mats.shape)
    # Every branch of the largest-component choice, and ties on the diagonal.
    special = np.array([np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]),
                        np.diag([-1.0, -1, 1])]).reshape(-1, 9)
    mats = np.vstack([mats, special])
    ref = np.empty((mats.shape[0], 4))
    for k in range(mats.shape[0]):
        mujoco.mju_mat2Quat(ref[k], mats[k])
    got = mat2quat(mats)
    assert np.array_equal(got.view(np.int64), ref.view(np.int64))


def _plain_simulate(scene, ref, plan):
    """The loop episodes were recorded with before the fast path: two half-steps per sample,
    the state copied from mjData, the TCP quaternion from MuJoCo per sample."""
    m = scene.model
    d = mujoco.MjData(m)
    n = ref.t.size
    d.qpos[:7] = ref.q_ref[0]
    d.qvel[:] = 0.0
    ctrl = np.hstack([ref.q_ref, ref.qd_ref])
    q, qd, tau = np.empty((n, 7)), np.empty((n, 7)), np.empty((n, 7))
    ee, quat = np.empty((n, 3)), np.empty((n, 4))
    force = np.zeros((n, 3))
    point = np.full((n, 3), np.nan)
    touch = plan.touches()[0]
    body = int(scene.link_body[touch.link])
    force[touch.k_on:touch.k_off] = touch.force[: touch.k_off - touch.k_on]
    for k in range(n):
        mujoco.mj_step1(m, d)
        q[k], qd[k] = d.qpos, d.qvel
        ee[k] = d.site_xpos[scene.tcp_site]
        mujoco.mju_mat2Quat(quat[k], d.site_xmat[scene.tcp_site])
        d.qfrc_applied[:] = 0.0
        if touch.k_on <= k < touch.k_off:
            p = d.xpos[body] + d.xmat[body].reshape(3, 3) @ touch.point_local
            point[k] = p
            mujoco.mj_applyFT(m, d, force[k], np.zeros(3), p, body, d.qfrc_applied)
        d.ctrl[:] = ctrl[k]
        mujoco.mj_step2(m, d)
        tau[k] = d.qfrc_actuator
    return q, qd, tau, ee, quat, point, force


def test_simulate_records_what_the_plain_loop_records(scene):
    from tatic.sim.dataset import make_trajectory

    cfg = load_config(None)
    _, ref = make_trajectory(cfg, scene, "id", 0)
    k_on = int(0.45 * ref.t.size)
    plan = scripted_push(scene, ref, link=5, s=0.4, force=[12.0, -6.0, 3.0], k_on=k_on,
                         duration_s=0.6, dt=cfg.robot.timestep)
    rec = simulate(scene, ref, plan)
    plain = _plain_simulate(scene, ref, plan)
    for name, want in zip(("q", "qd", "tau", "ee_pos", "ee_quat", "point", "force"), plain,
                          strict=True):
        got = getattr(rec, name)
        assert np.array_equal(got, want, equal_nan=True), name
    # The push acted (the comparison covers touched samples, not only free motion): the
    # joints' torques during it differ from those of the same motion untouched.
    assert np.isfinite(rec.point[:, 0]).sum() == 600
    free = simulate(scene, ref, None)
    assert np.abs(rec.tau[k_on + 300] - free.tau[k_on + 300]).max() > 0.5


def test_firmware_velocity_is_the_row_wise_filter():
    cfg = load_config(None).sensors
    rng = np.random.default_rng(7)
    q = np.cumsum(rng.standard_normal((3000, 7)) * 1e-3, axis=0)
    for qd0 in (None, rng.standard_normal(7), -0.0 * np.ones(7)):
        raw = np.empty_like(q)
        raw[0] = 0.0 if qd0 is None else qd0
        raw[1:] = np.diff(q, axis=0) / 1e-3
        a = 1.0 - np.exp(-2.0 * np.pi * cfg.velocity_cutoff_hz * 1e-3)
        want = np.empty_like(raw)
        y = raw[0].copy()
        for k in range(raw.shape[0]):
            y += a * (raw[k] - y)
            want[k] = y
        got = sensors.firmware_velocity(q, cfg, 1e-3, qd0)
        assert np.array_equal(got.view(np.int64), want.view(np.int64))


def test_ik_solve_is_the_plain_damped_least_squares(scene):
    ik = IKSolver(scene)
    p0, r0 = ik.fk(READY_Q)
    rng = np.random.default_rng(11)

    def plain(p, r, q0, iters=60, tol=2e-6, posture_gain=0.05):
        q = q0.copy()
        for _ in range(iters):
            ik.d.qpos[:7] = q
            mujoco.mj_kinematics(ik.m, ik.d)
            mujoco.mj_comPos(ik.m, ik.d)
            pc = ik.d.site_xpos[ik.site]
            a, b = ik.d.site_xmat[ik.site].reshape(3, 3), r
            e_rot = 0.5 * np.array([
                a[1, 0] * b[2, 0] - a[2, 0] * b[1, 0] + a[1, 1] * b[2, 1] - a[2, 1] * b[1, 1]
                + a[1, 2] * b[2, 2] - a[2, 2] * b[1, 2],
                a[2, 0] * b[0, 0] - a[0, 0] * b[2, 0] + a[2, 1] * b[0, 1] - a[0, 1] * b[2, 1]
                + a[2, 2] * b[0, 2] - a[0, 2] * b[2, 2],
                a[0, 0] * b[1, 0] - a[1, 0] * b[0, 0] + a[0, 1] * b[1, 1] - a[1, 1] * b[0, 1]
                + a[0, 2] * b[1, 2] - a[1, 2] * b[0, 2]])
            e = np.concatenate([p - pc, e_rot])
            if float(np.linalg.norm(e)) < tol:
                break
            mujoco.mj_jacSite(ik.m, ik.d, ik.jp, ik.jr, ik.site)
            j = np.vstack([ik.jp[:, :7], ik.jr[:, :7]])
            pinv = j.T @ np.linalg.inv(j @ j.T + 1e-4 * _EYE6)
            dq = pinv @ e + (_EYE7 - pinv @ j) @ (posture_gain * (READY_Q - q))
            q = np.clip(q + dq, ik.lo, ik.hi)
        return q

    for _ in range(5):
        target = p0 + rng.uniform(-0.15, 0.15, 3)
        q0 = READY_Q + rng.uniform(-0.1, 0.1, 7)
        want = plain(target, r0, q0)
        got = ik.solve(target, r0, q0)
        assert np.array_equal(got, want)


def test_query_sequence_is_the_streaming_monitor():
    # Runs of planner states: both candidates open at equal cost (ambiguous), one of them
    # blocked, a clear preference; short runs too, so the smoother's hysteresis is crossed.
    states = [((1, 1), (0.5, 0.5)), ((1, 0), (0.4, 0.9)), ((1, 1), (0.3, 0.9)),
              ((1, 1), (0.6, 0.61)), ((0, 1), (0.5, 0.5))]
    lengths = [40, 3, 60, 2, 25, 1, 50, 30]
    rows = [states[i % len(states)] for i in range(len(lengths))]
    chi = np.concatenate([np.tile(r[0], (k, 1)) for r, k in zip(rows, lengths, strict=True)])
    costs = np.concatenate([np.tile(r[1], (k, 1)) for r, k in zip(rows, lengths, strict=True)])
    n = chi.shape[0]
    batch = monitor.query_sequence(chi, costs)
    qm = monitor.QueryMonitor()
    stream = [qm.step(chi[t], costs[t]) for t in range(n)]
    assert batch.tolist() == [int(s) for s in stream]
    assert len(set(batch.tolist())) == 2  # both answers occur: the smoother was exercised


def test_lowpass_rejects_what_it_cannot_filter():
    import tatic_core as tc

    with pytest.raises(ValueError, match="NaN or Inf"):
        tc.lowpass_first_order(np.zeros((4, 2)), float("nan"))
    with pytest.raises(TypeError):
        tc.lowpass_first_order(np.zeros(4), 0.5)  # one column must still be (N, 1)
    out = tc.lowpass_first_order(np.zeros((0, 3)), 0.5)
    assert out.shape == (0, 3)
