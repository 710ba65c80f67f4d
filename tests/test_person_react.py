"""The person reacts to a wrong answer: a Stop the arm answers by slowing down is pushed on,
firmer, until the arm holds (tatic.sim.config.ReactConfig), in the one person module that the
dataset and `tatic sim` share; recorded episodes are unchanged by it."""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from tatic.sim.config import ReactConfig, config_to_dict, load_config
from tatic.sim.person import Noise, Push, Timing
from tatic.sim.robot.executor import Executor, ExecutorConfig
from tatic.sim.robot.human import ScenarioHuman
from tatic.sim.robot.scenario import Correction, load_scenario
from tatic.sim.scene import READY_Q, build_scene

DT = 1e-3
CFG = load_config()


def _push(n: int = 600) -> Push:
    z = np.zeros(n)
    return Push(Timing(n=n, magnitude=10.0, rise=0.1, release=0.1),
                Noise(np.zeros((n, 3)), z, z), DT)


def test_a_push_nobody_reacts_to_is_its_profile_and_insisting_pushes_on_firmer():
    p = _push()
    assert np.allclose([p.step() for _ in range(700)][:600], p.profile())
    p = _push()
    f = [p.step() for _ in range(300)]
    assert p.insist(1.5, 0.2, 1.0)
    assert not p.insist(2.0, 0.2, 1.0)  # once per push
    f += [p.step() for _ in range(1500)]
    f = np.asarray(f)
    assert f[299] == pytest.approx(10.0)
    assert f[500] == pytest.approx(15.0)  # ramped to gain x peak in 0.2 s
    assert f[1250] == pytest.approx(15.0)  # past the planned 0.6 s: still pushing
    assert f[1299] > 0 and f[1400] == 0.0 and p.done  # gave up after 1 s, then released
    # Released while insisting (the arm held): from the firmer level, in the release time.
    p = _push()
    for _ in range(300):
        p.step()
    p.insist(1.5, 0.2, 5.0)
    g = [p.step() for _ in range(400)]
    p.release()
    g += [p.step() for _ in range(200)]
    assert g[399] == pytest.approx(15.0) and g[-1] == 0.0 and p.done
    # Not once the person has begun to let go.
    p = _push()
    for _ in range(560):
        p.step()
    assert not p.insist(1.5, 0.2, 1.0)


@pytest.fixture(scope="module")
def arm():
    scene = build_scene(CFG)
    d = mujoco.MjData(scene.model)
    d.qpos[:7] = READY_Q
    mujoco.mj_kinematics(scene.model, d)
    return scene, d


def _stop(arm, human, slow_at: int | None, hold_at: int | None, seed: int = 3,
          n: int = 4000) -> tuple[np.ndarray, dict]:
    scene, d = arm
    ex = Executor(scene, READY_Q, DT, ExecutorConfig())
    ex.v_ref = np.array([0.0, 0.12, 0.0])
    h = ScenarioHuman(scene, load_scenario(), DT, seed=seed, human=human)
    h.E = h.frame.update(ex.v_ref)
    act = h._start(0, Correction("stop"), 0.0, d, ex)
    out = []
    for k in range(n):
        if slow_at is not None and k == slow_at:
            ex.v_ref = np.array([0.0, 0.04, 0.0])  # the arm slows to a third ...
        if hold_at is not None and k == hold_at:
            ex.hold = True  # ... and, later, holds
        f = h._push_force(act, k * DT, ex)
        if f is None:
            break
        out.append(float(np.linalg.norm(f)))
    return np.asarray(out), act.log


def test_a_stop_answered_by_slowing_is_pushed_on_firmer_until_the_arm_holds(arm):
    plain, log0 = _stop(arm, CFG.human, None, None)
    assert "insisted_at" not in log0 and log0["released_because"] == "duration"
    slowed, log1 = _stop(arm, CFG.human, 150, None)
    r = CFG.human.react
    assert r.notice[0] <= log1["insisted_at"] - 0.150 <= r.notice[1] + 0.002
    k = round(log1["insisted_at"] / DT)
    assert np.allclose(slowed[:k], plain[:k])  # the same push until the reaction
    assert slowed.size > plain.size  # pushed on past the planned duration ...
    assert slowed[k:].max() > 1.25 * plain.max()  # ... and firmer
    assert log1["released_because"] == "gave_up"
    held, log2 = _stop(arm, CFG.human, 150, 900)
    assert log2["released_because"] == "held" and held.size < slowed.size
    # Disabled: the person of the sessions before (never reacts).
    off, log3 = _stop(arm, replace(CFG.human, react=replace(r, enabled=False)), 150, None)
    assert "insisted_at" not in log3 and np.allclose(off, plain)


def test_the_reaction_is_no_part_of_a_datasets_fingerprint():
    d = config_to_dict(CFG, closed_loop=False)
    assert "react" not in d["human"]
    d["dataset"].pop("seed")
    # The shipped generator config keeps v3's fingerprint (docs/benchmark-card.md).
    assert hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16] == \
        "fd952833756e1157"
    assert config_to_dict(CFG)["human"]["react"]["enabled"] is True
    with pytest.raises(Exception, match="slowed"):
        ReactConfig(slowed=1.5).validate("human.react")
