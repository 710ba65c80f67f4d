"""Checks of tatic's own Panda description (models/robots/panda) with independent libraries.

Pinocchio and MuJoCo parse the URDF independently; the kinematics are compared against a
modified-DH product computed here with numpy from Franka's published table.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

PANDA_DIR = Path(__file__).resolve().parents[1] / "python/tatic/models/robots/panda"
URDF = PANDA_DIR / "panda.urdf"
TATIC_JSON = PANDA_DIR / "panda.tatic.json"

ARM_LINKS = [f"panda_link{i}" for i in range(1, 8)]
JOINTS = [f"panda_joint{i}" for i in range(1, 8)]

# Franka's modified-DH table (Craig): a_{i-1}, d_i, alpha_{i-1}; flange: d = 0.107.
DH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
]
D_FLANGE = 0.107

# Published masses: Gaz et al. 2019 (links 1..7) + Franka hand 0.73 kg.
GAZ_MASSES = [4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522]
HAND_MASS = 0.73

# Franka's published joint limits for the Panda.
LIMITS = [
    (-2.8973, 2.8973, 87.0, 2.1750),
    (-1.7628, 1.7628, 87.0, 2.1750),
    (-2.8973, 2.8973, 87.0, 2.1750),
    (-3.0718, -0.0698, 87.0, 2.1750),
    (-2.8973, 2.8973, 12.0, 2.6100),
    (-0.0175, 3.7525, 12.0, 2.6100),
    (-2.8973, 2.8973, 12.0, 2.6100),
]


def _rx(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _tx(a):
    T = np.eye(4)
    T[0, 3] = a
    return T


def _tz(d):
    T = np.eye(4)
    T[2, 3] = d
    return T


def dh_flange(q):
    T = np.eye(4)
    for (a, d, alpha), qi in zip(DH, q, strict=True):
        T = T @ _rx(alpha) @ _tx(a) @ _rz(qi) @ _tz(d)
    return T @ _tz(D_FLANGE)


def random_q(rng, n=5):
    lo = np.array([l[0] for l in LIMITS])
    hi = np.array([l[1] for l in LIMITS])
    return [lo + (hi - lo) * rng.random(7) for _ in range(n)]


def _floats(s):
    return [float(v) for v in s.split()]


def _urdf_links():
    """name -> {"mass", "com", "inertia" (3x3) or None, "collision": [geoms]}, via ElementTree."""
    root = ET.parse(URDF).getroot()
    out = {}
    for link in root.findall("link"):
        entry = {"mass": 0.0, "com": np.zeros(3), "inertia": None, "collision": []}
        inert = link.find("inertial")
        if inert is not None:
            entry["mass"] = float(inert.find("mass").get("value"))
            org = inert.find("origin")
            if org is not None:
                entry["com"] = np.array(_floats(org.get("xyz", "0 0 0")))
                assert _floats(org.get("rpy", "0 0 0")) == [0.0, 0.0, 0.0]
            i = inert.find("inertia")
            g = {k: float(i.get(k)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
            entry["inertia"] = np.array(
                [
                    [g["ixx"], g["ixy"], g["ixz"]],
                    [g["ixy"], g["iyy"], g["iyz"]],
                    [g["ixz"], g["iyz"], g["izz"]],
                ]
            )
        for col in link.findall("collision"):
            org = col.find("origin")
            xyz = np.array(_floats(org.get("xyz", "0 0 0"))) if org is not None else np.zeros(3)
            rpy = _floats(org.get("rpy", "0 0 0")) if org is not None else [0.0, 0.0, 0.0]
            geo = col.find("geometry")[0]
            entry["collision"].append((geo.tag, dict(geo.attrib), xyz, rpy))
        out[link.get("name")] = entry
    return out


def _rpy_matrix(r, p, y):
    return (_rz(y) @ np.array(
        [
            [math.cos(p), 0, math.sin(p), 0],
            [0, 1, 0, 0],
            [-math.sin(p), 0, math.cos(p), 0],
            [0, 0, 0, 1],
        ]
    ) @ _rx(r))[:3, :3]


def _inside(point, geom, tol=1e-9):
    tag, attr, xyz, rpy = geom
    R = _rpy_matrix(*rpy)
    p = R.T @ (np.asarray(point) - xyz)  # point in the primitive's own frame
    if tag == "cylinder":
        r, l = float(attr["radius"]), float(attr["length"])
        return math.hypot(p[0], p[1]) <= r + tol and abs(p[2]) <= l / 2 + tol
    if tag == "sphere":
        return np.linalg.norm(p) <= float(attr["radius"]) + tol
    if tag == "box":
        s = np.array(_floats(attr["size"]))
        return bool(np.all(np.abs(p) <= s / 2 + tol))
    raise AssertionError(f"unexpected collision geometry {tag}")


def _max_radius(geom):
    tag, attr, _, _ = geom
    if tag in ("cylinder", "sphere"):
        return float(attr["radius"])
    return float(np.max(_floats(attr["size"]))) / 2


@pytest.fixture(scope="module")
def pin():
    return pytest.importorskip("pinocchio")


@pytest.fixture(scope="module")
def mujoco():
    return pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def pin_model(pin):
    return pin.buildModelFromUrdf(str(URDF))


@pytest.fixture(scope="module")
def mj_model(mujoco):
    return mujoco.MjModel.from_xml_path(str(URDF))


def test_files_and_schema():
    assert URDF.is_file() and TATIC_JSON.is_file()
    data = json.loads(TATIC_JSON.read_text())
    assert data["schema"] == "tatic.robot/1"
    assert data["robot"] == "panda"
    assert (PANDA_DIR / data["urdf"]).resolve() == URDF.resolve()
    assert sorted(data["contact"]) == sorted(ARM_LINKS)
    fr = data["friction"]
    assert len(fr["viscous"]) == 7 and len(fr["coulomb"]) == 7
    assert all(v >= 0 for v in fr["viscous"]) and all(c >= 0 for c in fr["coulomb"])
    assert fr["coulomb_velocity"] == 0.02
    for key in ("kinematics", "inertia", "friction", "contact"):
        assert isinstance(data["sources"][key], str) and data["sources"][key]
    assert "<mesh" not in URDF.read_text()


def test_pinocchio_loads_7dof_and_total_mass(pin_model):
    m = pin_model
    assert m.nq == 7 and m.nv == 7
    assert [m.names[i] for i in range(1, m.njoints)] == JOINTS
    total = sum(m.inertias[i].mass for i in range(1, m.njoints))
    published = sum(GAZ_MASSES) + HAND_MASS
    assert abs(total - published) <= 0.01 * published
    # limits as published by Franka
    lo, hi = np.array(m.lowerPositionLimit), np.array(m.upperPositionLimit)
    np.testing.assert_allclose(lo, [l[0] for l in LIMITS])
    np.testing.assert_allclose(hi, [l[1] for l in LIMITS])
    np.testing.assert_allclose(np.array(m.effortLimit), [l[2] for l in LIMITS])
    np.testing.assert_allclose(np.array(m.velocityLimit), [l[3] for l in LIMITS])


def test_urdf_inertias_physical():
    links = _urdf_links()
    for name in ARM_LINKS + ["panda_hand"]:
        I = links[name]["inertia"]
        assert I is not None and links[name]["mass"] > 0
        ev = np.sort(np.linalg.eigvalsh(I))
        assert ev[0] > 0, name
        assert ev[0] + ev[1] >= ev[2], name  # triangle inequality
    for i, m in enumerate(GAZ_MASSES):
        assert links[f"panda_link{i + 1}"]["mass"] == m
    assert links["panda_hand"]["mass"] == HAND_MASS


def test_forward_kinematics_matches_modified_dh(pin, pin_model):
    m = pin_model
    d = m.createData()
    fid = m.getFrameId("panda_link8")
    rng = np.random.default_rng(0)
    for q in [np.zeros(7)] + random_q(rng, 5):
        pin.framesForwardKinematics(m, d, q)
        T_pin = d.oMf[fid].homogeneous
        np.testing.assert_allclose(T_pin, dh_flange(q), rtol=0, atol=1e-12)


def test_hand_rotated_minus_quarter_turn(pin, pin_model):
    m = pin_model
    d = m.createData()
    pin.framesForwardKinematics(m, d, np.zeros(7))
    f8 = d.oMf[m.getFrameId("panda_link8")]
    fh = d.oMf[m.getFrameId("panda_hand")]
    rel = (f8.inverse() * fh).homogeneous
    np.testing.assert_allclose(rel, _rz(-math.pi / 4), atol=1e-12)


def test_mujoco_bodies_and_inertias_match_urdf(mujoco, mj_model):
    m = mj_model
    links = _urdf_links()
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, m.nbody)]
    assert sorted(names) == sorted(links)
    assert m.nv == 7
    for b, name in enumerate(names, start=1):
        ref = links[name]
        assert m.body_mass[b] == pytest.approx(ref["mass"], abs=1e-12), name
        if ref["inertia"] is None:
            continue
        np.testing.assert_allclose(m.body_ipos[b], ref["com"], atol=1e-12, err_msg=name)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, m.body_iquat[b])
        R = R.reshape(3, 3)
        I = R @ np.diag(m.body_inertia[b]) @ R.T
        np.testing.assert_allclose(I, ref["inertia"], atol=1e-10, err_msg=name)


def test_mujoco_inverse_dynamics_matches_pinocchio_rnea(pin, pin_model, mujoco, mj_model):
    m = mj_model
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    m.dof_damping[:] = 0.0
    m.dof_armature[:] = 0.0
    m.dof_frictionloss[:] = 0.0
    d = mujoco.MjData(m)
    pd = pin_model.createData()
    np.testing.assert_allclose(m.opt.gravity, pin_model.gravity.linear)
    rng = np.random.default_rng(1)
    for q in [np.zeros(7)] + random_q(rng, 5):
        d.qpos[:] = q
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        mujoco.mj_inverse(m, d)
        tau_pin = pin.rnea(pin_model, pd, q, np.zeros(7), np.zeros(7))
        np.testing.assert_allclose(d.qfrc_inverse, tau_pin, rtol=0, atol=1e-9)
        assert np.abs(tau_pin).max() > 1.0  # gravity is on


def test_contact_segments_inside_collision_geometry():
    data = json.loads(TATIC_JSON.read_text())
    links = _urdf_links()
    for name in ARM_LINKS:
        seg = data["contact"][name]
        a, b, r = np.array(seg["a"], float), np.array(seg["b"], float), float(seg["radius"])
        assert a.shape == (3,) and b.shape == (3,)
        assert r > 0
        assert np.linalg.norm(b - a) > 0.05, name
        geoms = links[name]["collision"]
        assert geoms, name
        assert r <= max(_max_radius(g) for g in geoms) + 1e-9, name
        for s in np.linspace(0.0, 1.0, 21):  # endpoints and the whole centerline
            p = a + s * (b - a)
            assert any(_inside(p, g) for g in geoms), (name, s, p)
