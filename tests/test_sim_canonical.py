"""The canonical frame of Eq. 11-14 (tatic.features.canonical)."""

from __future__ import annotations

import numpy as np

from tatic.features import canonical


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_frame_is_a_rotation_aligned_with_motion() -> None:
    v = np.tile([0.1, 0.05, 0.02], (30, 1))
    e = canonical.frames(v)
    for et in e:
        np.testing.assert_allclose(et.T @ et, np.eye(3), atol=1e-9)
        assert np.linalg.det(et) > 0.999
    np.testing.assert_allclose(e[-1][:, 0], v[0] / np.linalg.norm(v[0]), atol=1e-9)
    assert e[-1][2, 1] == 0.0 or abs(e[-1][2, 1]) < 1e-9  # e2 is horizontal


def test_holds_forward_axis_when_reference_stops() -> None:
    v = np.vstack([np.zeros((3, 3)), np.tile([0.0, 0.2, 0.0], (20, 1)), np.zeros((10, 3))])
    e = canonical.frames(v, params=canonical.CanonicalParams(lambda_e=0.2))
    # Causal: before any motion the placeholder (world x); the first moving sample
    # initialises the frame (no smoothing from the placeholder); then held through the stop.
    np.testing.assert_allclose(e[0][:, 0], [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(e[3][:, 0], [0, 1, 0], atol=1e-9)
    np.testing.assert_allclose(e[-1][:, 0], [0, 1, 0], atol=1e-9)
    e = canonical.frames(v, initial_forward=np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(e[0][:, 0], [0, 1, 0], atol=1e-9)  # the planned direction


def test_yaw_of_the_scene_leaves_projections_unchanged() -> None:
    rng = np.random.default_rng(0)
    # Mostly horizontal motion: the vertical-motion fallback (Eq. 9) uses the hand's axis,
    # which is not part of this scene rotation.
    v = np.cumsum(rng.normal(0, 0.02, (50, 3)) * [1, 1, 0.2], axis=0) + [0.1, 0, 0]
    f = rng.normal(0, 10, (50, 3))
    r = _rz(0.7)
    a = canonical.project(canonical.frames(v), f)
    b = canonical.project(canonical.frames(v @ r.T), f @ r.T)
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_smoothing_moves_geodesically_towards_target() -> None:
    cf = canonical.CanonicalFrame(canonical.CanonicalParams(lambda_e=0.5))
    cf.update(np.array([1.0, 0, 0]))
    e = cf.update(np.array([0.0, 1.0, 0]))
    ang = np.arctan2(e[1, 0], e[0, 0])
    assert abs(ang - np.pi / 4) < 1e-9


def test_vertical_motion_uses_the_hand_axis() -> None:
    # Eq. 12: with e1 parallel to z, the auxiliary axis is the hand's y axis, so e2 must follow
    # the hand's yaw; a fallback that ignored R_ee would give the same e2 for both hands.
    seconds = []
    for yaw in (0.3, 1.4):
        r_ee = _rz(yaw)
        e = canonical.CanonicalFrame().update(np.array([0, 0, 0.1]), r_ee)
        np.testing.assert_allclose(e[:, 0], [0, 0, 1], atol=1e-9)
        np.testing.assert_allclose(e.T @ e, np.eye(3), atol=1e-9)
        a = r_ee @ np.array([0.0, 1.0, 0.0])
        e2 = np.cross(a, e[:, 0])
        np.testing.assert_allclose(e[:, 1], e2 / np.linalg.norm(e2), atol=1e-9)
        seconds.append(e[:, 1])
    assert abs(float(seconds[0] @ seconds[1])) < 0.5


def test_so3_log_exp_roundtrip() -> None:
    rng = np.random.default_rng(1)
    for _ in range(50):
        w = rng.normal(size=3)
        w *= rng.uniform(0, np.pi - 1e-3) / np.linalg.norm(w)
        np.testing.assert_allclose(canonical.so3_log(canonical.so3_exp(w)), w, atol=1e-7)
