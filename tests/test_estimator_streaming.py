"""The streaming API a 1 kHz daemon lives on: timestamps and gaps, one result that carries
everything (and nothing stale), the block call, the paper's fit from last_fit, threads."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import tatic_core as tc

from synth import record, smooth_motion

FORCE = np.array([8.0, -12.0, 5.0])
POSTERIOR = {"isolation": "posterior", "tau_th": 0.15}


def _noisy(rec, seed: int = 3) -> np.ndarray:  # noqa: ANN001
    return rec.tau + np.random.default_rng(seed).normal(0, 0.05, rec.tau.shape)


def test_timestamps_at_the_nominal_rate_change_nothing(panda: tc.Robot) -> None:
    rec = record(panda, link=4, s=0.5, force=FORCE, onset=300, offset=800, samples=1000)
    tau = _noisy(rec)
    ref = tc.ContactEstimator(panda, POSTERIOR).process(rec.q, rec.qd, tau)
    t = 12.5 + np.arange(len(tau)) * 1e-3
    timed = tc.ContactEstimator(panda, POSTERIOR).process(rec.q, rec.qd, tau, T=t)
    np.testing.assert_allclose(timed["tau_ext"], ref["tau_ext"], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(timed["link"], ref["link"])
    assert not timed["gap"].any()


def test_momentum_observer_integrates_over_the_real_dt(panda: tc.Robot) -> None:
    """Every other sample dropped (a 2 ms period): with the timestamps the observer still
    converges to the contact torque; assuming 1 ms it does not."""
    rec = record(panda, link=5, s=0.3, force=FORCE, onset=300, offset=1400, samples=1600)
    keep = np.arange(0, 1600, 2)
    cfg = {"observer": "momentum", "momentum_gain": 100.0}
    args = (rec.q[keep], rec.qd[keep], rec.tau[keep])
    timed = tc.ContactEstimator(panda, cfg).process(*args, T=keep * 1e-3)
    naive = tc.ContactEstimator(panda, cfg).process(*args)
    late = (keep >= 600) & (keep < 1400)
    scale = np.abs(rec.tau_ext[keep][late]).max()
    err_timed = np.abs(timed["tau_ext"][late] - rec.tau_ext[keep][late]).max()
    err_naive = np.abs(naive["tau_ext"][late] - rec.tau_ext[keep][late]).max()
    assert err_timed < 0.05 * scale
    assert err_naive > 0.2 * scale
    assert np.allclose(timed["dt"][1:], 2e-3)


def test_a_gap_restarts_the_estimator_explicitly(panda: tc.Robot) -> None:
    rec = record(panda, link=4, s=0.5, force=FORCE, onset=200, offset=900, samples=1000)
    tau = _noisy(rec)
    est = tc.ContactEstimator(panda, POSTERIOR)
    t = 0.0
    results = []
    for k in range(len(tau)):
        t += 1e-3 if k != 600 else 0.5  # half a second lost in the middle of the contact
        results.append(est.step(rec.q[k], rec.qd[k], tau[k], t=t))
    assert results[599].contact and results[599].fit is not None
    gap = results[600]
    assert gap.gap and not gap.contact and gap.fit is None and gap.link == -1
    assert not gap.posterior.any()
    assert sum(r.gap for r in results) == 1
    # Short jitter (1.5 ms) is integrated, not a gap.
    assert not est.step(rec.q[0], rec.qd[0], tau[0], t=t + 1.5e-3).gap
    with pytest.raises(ValueError, match="timestamps must increase"):
        est.step(rec.q[0], rec.qd[0], tau[0], t=t)
    with pytest.raises(ValueError, match="dt or t"):
        est.step(rec.q[0], rec.qd[0], tau[0], dt=1e-3, t=t + 1.0)
    with pytest.raises(ValueError, match="dt must be"):
        est.step(rec.q[0], rec.qd[0], tau[0], dt=0.0)
    with pytest.raises(ValueError, match="timestamps must increase"):
        est.process(rec.q[:3], rec.qd[:3], tau[:3], T=[5.0, 5.0, 5.001])


def test_one_result_carries_everything_and_nothing_stale(panda: tc.Robot) -> None:
    onset, offset = 300, 900
    rec = record(panda, link=4, s=0.5, force=FORCE, onset=onset, offset=offset, samples=1300)
    tau = _noisy(rec)
    est = tc.ContactEstimator(panda, POSTERIOR)
    window = est.config["window"]
    seen_fit = released = False
    for k in range(len(tau)):
        r = est.step(rec.q[k], rec.qd[k], tau[k])
        if not r.contact:
            assert r.fit is None and r.link == -1 and not r.posterior.any()
            assert not r.fit_new and not r.settled
            released |= seen_fit
            continue
        assert abs(r.posterior.sum() - 1.0) < 1e-9
        if r.fit is not None:
            seen_fit = True
            fit = r.fit
            assert fit["new"] == r.fit_new and fit["kind"] == "surface"
            assert fit["point"].shape == fit["f"].shape == fit["point_link"].shape == (3,)
            assert fit["link"] == r.link == r.link_post
        if r.fit_new:
            assert est.estimate()["sample"] == r.fit["sample"]
    assert seen_fit and released
    # fit_new fires once per window of contact, never in between.
    out = tc.ContactEstimator(panda, POSTERIOR).process(rec.q, rec.qd, tau)
    starts = np.flatnonzero(out["contact"][1:] & ~out["contact"][:-1]) + 1
    news = np.flatnonzero(out["fit_new"])
    assert len(news) > 5 and ((news - starts[0] + 1) % window == 0).all()


def test_posterior_settles_on_the_pushed_link_and_finds_the_point(panda: tc.Robot) -> None:
    link, s = 4, 0.5
    rec = record(panda, link=link, s=s, force=FORCE, onset=200, offset=1200, samples=1300)
    out = tc.ContactEstimator(panda, POSTERIOR).process(rec.q, rec.qd, _noisy(rec))
    k = 1150
    assert out["settled"][k] and out["link"][k] == link and out["posterior"][k, link] > 0.9
    # synth pushes at the centreline point; the surface fit reports where the force's line of
    # action enters the capsule, so compare the lines, not the points.
    a, b, radius = panda.contact_segment(link)
    rot, pos = panda.link_pose(rec.q[k], link)
    centre = rot @ (a + s * (b - a)) + pos
    p = out["fit_point"][k]
    f = out["fit_f"][k]
    offset = p - centre
    dist = np.linalg.norm(offset - f * (offset @ f) / (f @ f))
    assert dist < 0.02, dist  # the 2 cm target; the grid plus parabola resolves ~1 cm
    assert np.linalg.norm(f - FORCE) < 0.1 * np.linalg.norm(FORCE)
    # The point lies on the capsule surface, and the force pushes into it.
    pl = out["fit_point_link"][k]
    u = np.clip((pl - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    axis_pt = a + u * (b - a)
    assert abs(np.linalg.norm(pl - axis_pt) - radius) < 1e-9
    assert (rot.T @ f) @ (axis_pt - pl) > 0


def test_block_call_matches_step_by_step(panda: tc.Robot) -> None:
    rec = record(panda, link=4, s=0.5, force=FORCE, onset=300, offset=800, samples=1000)
    tau = _noisy(rec)
    one = tc.ContactEstimator(panda, POSTERIOR)
    blk = tc.ContactEstimator(panda, POSTERIOR)
    t = np.arange(len(tau)) * 1e-3
    before = False
    for start in range(0, len(tau), 20):
        sl = slice(start, start + 20)
        rs = [one.step(rec.q[k], rec.qd[k], tau[k], t=t[k]) for k in range(start, start + 20)]
        rb = blk.step_block(rec.q[sl], rec.qd[sl], tau[sl], T=t[sl])
        last = rs[-1]
        np.testing.assert_array_equal(rb.tau_ext, last.tau_ext)
        np.testing.assert_array_equal(rb.posterior, last.posterior)
        assert (rb.contact, rb.link, rb.link_rule, rb.settled, rb.eta_bar) == (
            last.contact, last.link, last.link_rule, last.settled, last.eta_bar)
        assert rb.fit_new == any(r.fit_new for r in rs) and rb.samples == 20
        assert rb.contact_samples == sum(r.contact for r in rs)
        states = [before] + [r.contact for r in rs]
        assert rb.onset == any(b and not a for a, b in zip(states[:-1], states[1:], strict=True))
        assert rb.release == any(a and not b for a, b in zip(states[:-1], states[1:], strict=True))
        before = last.contact
        if last.fit is not None:
            np.testing.assert_array_equal(rb.fit["point"], last.fit["point"])
    with pytest.raises(ValueError, match="same shape"):
        blk.step_block(rec.q[:20], rec.qd[:19], tau[:20])
    with pytest.raises(ValueError, match="empty block"):
        blk.step_block(rec.q[:0], rec.qd[:0], tau[:0])


def test_last_fit_is_the_papers_unweighted_fit(panda: tc.Robot) -> None:
    rec = record(panda, link=5, s=0.4, force=FORCE, onset=200, offset=900, samples=900)
    tau = _noisy(rec)
    cfg = {"isolation": "fit", "isolation_weighted": True, "W_tau": [1, 1, 1, 3, 5, 8, 9],
           "tau_th": 0.15}
    est = tc.ContactEstimator(panda, cfg)
    out = est.process(rec.q, rec.qd, tau)
    last = est.last_fit()
    assert last is not None and last["weighted"] is False and last["costs_weighted"] is True
    w = est.config["window"]
    k = np.flatnonzero(out["fit_new"])[-1]
    win = slice(k - w + 1, k + 1)
    ref = tc.fit_contact(panda, last["link"], rec.q[win], out["tau_ext"][win],
                         f_max=est.config["F_max"], reg=est.config["reg"])
    assert abs(ref["s"] - last["s"]) < 1e-9
    np.testing.assert_allclose(ref["f"], last["f"], atol=1e-9)


def test_robot_is_safe_to_share_between_threads(panda: tc.Robot) -> None:
    q, qd, qdd = smooth_motion(panda, 400, 1e-3, seed=4)
    expect_tau = panda.rnea(q, qd, qdd)
    expect_m = panda.mass_matrix(q)
    errors: list[BaseException] = []

    def work(i: int) -> None:
        try:
            for _ in range(30):
                np.testing.assert_array_equal(panda.rnea(q, qd, qdd), expect_tau)
                np.testing.assert_array_equal(panda.mass_matrix(q), expect_m)
                panda.point_jacobian(q[i], 6, [0.0, 0.0, 0.1])
                panda.link_pose(q[i], "panda_link7")
                panda.coriolis_matrix(q[:50], qd[:50])
        except BaseException as exc:  # noqa: BLE001 - collected and re-raised below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors, errors[0]


def test_new_config_keys_are_checked(panda: tc.Robot) -> None:
    for cfg, needle in [
        ({"isolation": "posteror"}, "'posterior'"),
        ({"max_gap": 0.0}, "max_gap"),
        ({"posterior_forget": 1.5}, "posterior_forget"),
        ({"surface_grid": [1, 2]}, "surface_grid"),
        ({"surface_grid": "fine"}, "got 'fine'"),
        ({"cone_angle_deg": 95}, "cone_angle_deg"),
        ({"threshold": "high"}, "got 'high'"),
        ({"bias_time": -1}, "bias_time"),
    ]:
        with pytest.raises(ValueError, match=needle):
            tc.ContactEstimator(panda, cfg)
    with pytest.raises(ValueError) as exc:
        tc.ContactEstimator(panda, {"treshold": 1.0})
    msg = str(exc.value)
    assert msg.count("config") == 1 and "isolation_weighted" in msg and "isolation_min_gain" in msg


def test_bias_compensation_removes_a_model_offset_but_not_the_push(panda: tc.Robot) -> None:
    onset, offset = 2500, 3200
    rec = record(panda, link=4, s=0.5, force=FORCE, onset=onset, offset=offset, samples=3600)
    offset_nm = np.array([0.8, -0.6, 0.4, 0.5, 0.0, 0.0, 0.0])  # e.g. a payload nobody modelled
    tau = _noisy(rec) + offset_nm
    cfg = {"tau_th": 1.0, "threshold": 8.0, "W_tau": 5.0}
    plain = tc.ContactEstimator(panda, cfg).process(rec.q, rec.qd, tau)
    est = tc.ContactEstimator(panda, cfg | {"bias_time": 0.5})
    comp = est.process(rec.q, rec.qd, tau)
    free = slice(1500, onset)
    # tau_ext = model - tau_meas: an unmodelled torque in tau_meas shows up negated.
    assert np.abs(plain["tau_ext"][free].mean(axis=0) + offset_nm).max() < 0.05
    assert np.abs(comp["tau_ext"][free].mean(axis=0)).max() < 0.05
    # The push itself survives: the bias froze before it, and tau_ext is the contact torque.
    k = slice(onset + 300, offset)
    assert comp["contact"][k].all()
    err = np.abs(comp["tau_ext"][k] - rec.tau_ext[k]).mean(axis=0)
    assert err.max() < 0.1, err
