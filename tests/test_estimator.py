"""The estimator on torques synthesized from known contacts (paper Eq. 3-7)."""

from __future__ import annotations

import numpy as np
import pytest

import tatic_core as tc

from synth import contact_torque, record, smooth_motion

FORCE = np.array([8.0, -12.0, 5.0])


@pytest.mark.parametrize("observer", ["residual", "momentum"])
def test_step_and_process_agree_exactly(panda: tc.Robot, observer: str) -> None:
    rec = record(panda, link=4, s=0.5, force=FORCE, onset=400, offset=900)
    rng = np.random.default_rng(3)
    tau = rec.tau + rng.normal(0, 0.05, rec.tau.shape)
    config = {"observer": observer, "isolation": "fit"}
    batch = tc.ContactEstimator(panda, config).process(rec.q, rec.qd, tau)
    est = tc.ContactEstimator(panda, config)
    for k in range(len(rec.q)):
        r = est.step(rec.q[k], rec.qd[k], tau[k])
        np.testing.assert_array_equal(r.tau_ext, batch["tau_ext"][k])
        assert r.eta_bar == batch["eta_bar"][k]
        assert (r.contact, r.link, r.link_rule, r.link_fit) == (
            batch["contact"][k],
            batch["link"][k],
            batch["link_rule"][k],
            batch["link_fit"][k],
        )


def test_residual_with_true_qdd_is_the_contact_torque(panda: tc.Robot) -> None:
    rec = record(panda, link=5, s=0.3, force=FORCE, onset=300, offset=700)
    out = tc.ContactEstimator(panda, {}).process(rec.q, rec.qd, rec.tau, rec.qdd)
    np.testing.assert_allclose(out["tau_ext"], rec.tau_ext, atol=1e-9)


def test_momentum_observer_converges_to_contact_torque(panda: tc.Robot) -> None:
    rec = record(panda, link=5, s=0.3, force=FORCE, onset=300, offset=1200, samples=1500)
    gain = 100.0
    out = tc.ContactEstimator(panda, {"observer": "momentum", "momentum_gain": gain}).process(
        rec.q, rec.qd, rec.tau
    )
    # First-order convergence with time constant 1/K = 10 ms: after 100 ms it is within 1e-3
    # of the constant-direction contact torque (the rest is Euler integration error).
    k = 300 + 100
    err = np.abs(out["tau_ext"][k:1200] - rec.tau_ext[k:1200]).max()
    assert err < 0.02 * np.abs(rec.tau_ext[k:1200]).max()
    assert np.abs(out["tau_ext"][100:290]).max() < 0.02


@pytest.mark.parametrize("observer", ["residual", "momentum"])
def test_detector_fires_on_push_not_on_free_motion(panda: tc.Robot, observer: str) -> None:
    rng = np.random.default_rng(4)
    onset, offset = 600, 1300
    rec = record(panda, link=4, s=0.5, force=FORCE, onset=onset, offset=offset, samples=2000)
    tau = rec.tau + rng.normal(0, 0.05, rec.tau.shape)
    # Distal joints see ~0.2 Nm from a 15 N wrist push, so Eq. 5 needs thresholds near the
    # noise floor (3 sigma) to name the right link.
    config = {"observer": observer, "tau_th": 0.15}
    out = tc.ContactEstimator(panda, config).process(rec.q, rec.qd, tau)
    contact = out["contact"]
    assert not contact[:onset].any(), "false alarm during free motion"
    fired = int(np.argmax(contact[onset:]))
    assert contact[onset:].any() and fired < 60, f"detection delay {fired} ms"
    assert contact[onset + 100 : offset].all()
    assert not contact[offset + 200 :].any(), "contact never cleared"
    assert (out["link"][onset + 100 : offset] == 4).mean() > 0.9
    assert (out["link"][~contact] == -1).all()


def test_noise_free_fit_recovers_link_position_and_force(panda: tc.Robot) -> None:
    rng = np.random.default_rng(5)
    q_all, _, _ = smooth_motion(panda, 400, 1e-3, seed=9)
    # Links 4..7 (index 3..6) carry enough joints to make (s, f) identifiable from one window.
    for link in range(3, 7):
        for _ in range(3):
            s = rng.uniform(0.1, 0.9)
            f = rng.normal(0, 10, 3)
            start = rng.integers(0, 380)
            q = q_all[start : start + 20]
            tau = np.array([contact_torque(panda, qk, link, s, f) for qk in q])
            fit = tc.fit_contact(panda, link, q, tau, f_max=150.0, reg=0.0)
            assert abs(fit["s"] - s) < 1e-6, (link, fit["s"], s)
            np.testing.assert_allclose(fit["f"], f, atol=1e-6)
            assert fit["cost"] < 1e-12
            iso = tc.isolate_contact(panda, q, tau, start=0, reg=0.0)
            assert iso["link"] == link


def test_force_bound_is_respected(panda: tc.Robot) -> None:
    q, _, _ = smooth_motion(panda, 20, 1e-3, seed=1)
    f = np.array([0.0, 80.0, 60.0])  # 100 N
    tau = np.array([contact_torque(panda, qk, 5, 0.5, f) for qk in q])
    fit = tc.fit_contact(panda, 5, q, tau, f_max=30.0)
    assert np.linalg.norm(fit["f"]) <= 30.0 + 1e-9
    assert fit["cost"] > 0


def test_rule_picks_too_proximal_near_a_joint_axis_and_fit_fixes_it(panda: tc.Robot) -> None:
    """A push whose line of action meets joint 5's axis leaves joint 5 silent; Eq. 5 then
    names link 4, fit-based isolation names link 5."""
    link = 4  # panda_link5, moved by joint index 4
    q = np.array([0.1, -0.3, 0.2, -2.0, 0.3, 1.7, 0.6])
    a, b, _ = panda.contact_segment(link)
    point_local = a + 0.6 * (b - a)
    rot, pos = panda.link_pose(q, link)
    p = rot @ point_local + pos
    z = rot[:, 2]  # the joint axis is the link frame's z for the Panda
    lever = p - pos
    f = 10.0 * lever / np.linalg.norm(lever) + 8.0 * z
    window = np.tile(q, (20, 1))
    tau = np.tile(panda.point_jacobian(q, link, point_local).T @ f, (20, 1))
    assert abs(tau[0, 4]) < 1e-9 and abs(tau[0, 3]) > 0.3
    est = tc.ContactEstimator(
        panda, {"isolation": "fit", "N_on": 1, "threshold": 0.1, "tau_th": 0.2}
    )
    tau_meas = panda.gravity_torque(q) - tau.repeat(3, axis=0)
    out = est.process(window.repeat(3, axis=0), np.zeros((60, 7)), tau_meas)
    assert out["link_rule"][-1] == 3
    assert out["link_fit"][-1] == 4 and out["link"][-1] == 4
    fit = est.last_fit()
    assert fit is not None and abs(fit["s"] - 0.6) < 1e-5
    np.testing.assert_allclose(fit["f"], f, atol=1e-4)


def test_isolation_criterion_and_weights(panda: tc.Robot) -> None:
    q, _, _ = smooth_motion(panda, 20, 1e-3, seed=2)
    f = np.array([5.0, -9.0, 4.0])
    tau = np.array([contact_torque(panda, qk, 5, 0.4, f) for qk in q])
    tau += np.random.default_rng(0).normal(0, 0.05, tau.shape)
    free = tc.isolate_contact(panda, q, tau, start=3)
    assert free["link"] == 5
    # A gain no candidate can reach keeps the start link; costs are still reported.
    held = tc.isolate_contact(panda, q, tau, start=3, min_gain=1e9)
    assert held["link"] == 3 and np.isfinite(held["costs"][3:]).all()
    assert np.isnan(held["costs"][:3]).all()
    # Row weights scale the cost quadratically and leave a consistent fit unchanged.
    w = [2.0] * 7
    fit = tc.fit_contact(panda, 5, q, tau)
    wfit = tc.fit_contact(panda, 5, q, tau, weights=w)
    assert abs(wfit["cost"] - 4 * fit["cost"]) < 1e-6 * max(fit["cost"], 1.0)
    np.testing.assert_allclose(wfit["f"], fit["f"], atol=1e-4)
    with pytest.raises(ValueError, match="weights need 7 values"):
        tc.fit_contact(panda, 5, q, tau, weights=[1.0, 2.0])
    with pytest.raises(ValueError, match="isolation_min_gain"):
        tc.isolate_contact(panda, q, tau, min_gain=-1.0)
