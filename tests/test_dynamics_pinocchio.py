"""tatic_core's dynamics equal Pinocchio's (an independent implementation) to 1e-9 relative,
on the Panda, the FR3 and on two URDFs of different structure written by the tests."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import tatic_core as tc

from robots import ARM6, GANTRY4

RTOL = 1e-9


@dataclass
class Pair:
    ours: tc.Robot
    pin_model: pin.Model
    pin_data: pin.Data
    # For each of our joints: (idx_q, nq, idx_v) in Pinocchio's vectors.
    index: list[tuple[int, int, int]]

    def q_pin(self, q: np.ndarray) -> np.ndarray:
        out = pin.neutral(self.pin_model)
        for qi, (iq, nq, _) in zip(q, self.index, strict=True):
            if nq == 2:  # continuous joints are (cos, sin) in Pinocchio
                out[iq : iq + 2] = [np.cos(qi), np.sin(qi)]
            else:
                out[iq] = qi
        return out

    def v_pin(self, v: np.ndarray) -> np.ndarray:
        out = np.zeros(self.pin_model.nv)
        for vi, (_, _, iv) in zip(v, self.index, strict=True):
            out[iv] = vi
        return out

    def perm(self) -> np.ndarray:
        return np.array([iv for _, _, iv in self.index])


def _pair(urdf: Path, lock: list[str] | None = None, gravity: np.ndarray | None = None) -> Pair:
    ours = tc.Robot.from_urdf(urdf)
    model = pin.buildModelFromUrdf(str(urdf))
    if lock:
        ids = [model.getJointId(name) for name in lock]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    if gravity is not None:
        ours.gravity = gravity
        model.gravity.linear = gravity
    index = []
    for name in ours.joint_names:
        jid = model.getJointId(name)
        j = model.joints[jid]
        index.append((j.idx_q, j.nq, j.idx_v))
    return Pair(ours, model, model.createData(), index)


@pytest.fixture(scope="module", params=["panda", "fr3", "arm6", "gantry4"])
def pair(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Pair:
    import tatic.models

    if request.param in ("panda", "fr3"):
        return _pair(tatic.models.urdf_path(request.param))
    d = tmp_path_factory.mktemp(request.param)
    path = d / f"{request.param}.urdf"
    if request.param == "arm6":
        path.write_text(ARM6)
        return _pair(path, lock=["side_lock"])
    path.write_text(GANTRY4)
    return _pair(path, gravity=np.array([0.7, -1.3, -9.6]))


def _close(ours: np.ndarray, ref: np.ndarray) -> None:
    scale = max(1.0, float(np.max(np.abs(ref))))
    np.testing.assert_allclose(ours, ref, rtol=RTOL, atol=RTOL * scale)


def _states(pair: Pair, rng: np.random.Generator, count: int = 25):
    n = pair.ours.dof
    for _ in range(count):
        yield rng.uniform(-2.5, 2.5, n), rng.uniform(-2.0, 2.0, n), rng.uniform(-5, 5, n)


def test_rnea(pair: Pair, rng: np.random.Generator) -> None:
    p = pair.perm()
    for q, qd, qdd in _states(pair, rng):
        qp, vp, ap = pair.q_pin(q), pair.v_pin(qd), pair.v_pin(qdd)
        ref = pin.rnea(pair.pin_model, pair.pin_data, qp, vp, ap)
        _close(pair.ours.rnea(q, qd, qdd), ref[p])


def test_mass_matrix_nle_gravity(pair: Pair, rng: np.random.Generator) -> None:
    p = pair.perm()
    for q, qd, _ in _states(pair, rng):
        qp = pair.q_pin(q)
        m = pin.crba(pair.pin_model, pair.pin_data, qp)
        m = np.triu(m) + np.triu(m, 1).T
        _close(pair.ours.mass_matrix(q), m[np.ix_(p, p)])
        nle = pin.nonLinearEffects(pair.pin_model, pair.pin_data, qp, pair.v_pin(qd))
        _close(pair.ours.nonlinear_effects(q, qd), nle[p])
        g = pin.computeGeneralizedGravity(pair.pin_model, pair.pin_data, qp)
        _close(pair.ours.gravity_torque(q), g[p])


def test_coriolis_matrix(pair: Pair, rng: np.random.Generator) -> None:
    p = pair.perm()
    for q, qd, _ in _states(pair, rng):
        c = pin.computeCoriolisMatrix(pair.pin_model, pair.pin_data, pair.q_pin(q), pair.v_pin(qd))
        _close(pair.ours.coriolis_matrix(q, qd), c[np.ix_(p, p)])


def test_link_pose_and_point_jacobian(pair: Pair, rng: np.random.Generator) -> None:
    p = pair.perm()
    model, data = pair.pin_model, pair.pin_data
    for q, _, _ in _states(pair, rng, count=10):
        qp = pair.q_pin(q)
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, qp)
        for name in pair.ours.frame_names:
            fid = model.getFrameId(name)
            if fid >= model.nframes:
                continue
            om = data.oMf[fid]
            r, pos = pair.ours.link_pose(q, name)
            _close(r, om.rotation)
            _close(pos, om.translation)
            point = rng.uniform(-0.2, 0.2, 3)
            jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            lever = om.rotation @ point
            skew = np.array(
                [[0, -lever[2], lever[1]], [lever[2], 0, -lever[0]], [-lever[1], lever[0], 0]]
            )
            ref = jac[:3] - skew @ jac[3:]
            _close(pair.ours.point_jacobian(q, name, point), ref[:, p])


def test_batched_forms_equal_single(pair: Pair, rng: np.random.Generator) -> None:
    n = pair.ours.dof
    q = rng.uniform(-2, 2, (6, n))
    qd = rng.uniform(-2, 2, (6, n))
    qdd = rng.uniform(-2, 2, (6, n))
    tau = pair.ours.rnea(q, qd, qdd)
    m = pair.ours.mass_matrix(q)
    c = pair.ours.coriolis_matrix(q, qd)
    assert tau.shape == (6, n) and m.shape == (6, n, n) and c.shape == (6, n, n)
    for i in range(6):
        np.testing.assert_array_equal(tau[i], pair.ours.rnea(q[i], qd[i], qdd[i]))
        np.testing.assert_array_equal(m[i], pair.ours.mass_matrix(q[i]))
        np.testing.assert_array_equal(c[i], pair.ours.coriolis_matrix(q[i], qd[i]))


def test_structure_is_what_the_urdf_says(tmp_path: Path) -> None:
    path = tmp_path / "arm6.urdf"
    path.write_text(ARM6)
    r = tc.Robot.from_urdf(path)
    assert r.joint_names == ["j1", "j2", "j3", "j4", "j5", "j6"]
    assert r.link_names == ["l1", "l2", "l3", "l4", "l5", "l6"]
    assert {"tool", "side", "base"} <= set(r.frame_names)
    # Choosing a sub-chain locks the rest at 0: j4..j6 locked equals the full model at q4..6=0.
    sub = tc.Robot.from_urdf(path, joints=["j1", "j2", "j3"])
    q = np.array([0.3, -0.7, 0.1])
    full_q = np.concatenate([q, np.zeros(3)])
    np.testing.assert_allclose(sub.gravity_torque(q), r.gravity_torque(full_q)[:3], atol=1e-12)
