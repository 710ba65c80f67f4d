"""Bad input raises ValueError with a clear message; nothing panics across the FFI boundary
(a Rust panic would surface as pyo3's PanicException, a BaseException, and fail these)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tatic_core as tc

from robots import ARM6

Z7 = np.zeros(7)


def _raises(match: str, fn, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=match):
        fn(*args, **kwargs)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_inputs(panda: tc.Robot, bad: float) -> None:
    q = Z7.copy()
    q[3] = bad
    _raises("NaN or Inf", panda.rnea, q, Z7, Z7)
    _raises("NaN or Inf", panda.rnea, Z7, q, Z7)
    _raises("NaN or Inf", panda.mass_matrix, q)
    _raises("NaN or Inf", panda.coriolis_matrix, Z7, q)
    _raises("NaN or Inf", panda.link_pose, q, "panda_link4")
    _raises("NaN or Inf", panda.point_jacobian, Z7, 3, [np.nan, 0, 0])
    est = tc.ContactEstimator(panda, {})
    _raises("NaN or Inf", est.step, Z7, Z7, q)
    _raises("NaN or Inf", est.process, np.zeros((5, 7)), np.zeros((5, 7)), np.full((5, 7), bad))
    _raises("NaN or Inf", tc.fit_contact, panda, 4, np.zeros((3, 7)), np.full((3, 7), bad))


def test_wrong_shapes(panda: tc.Robot) -> None:
    _raises(r"expected shape \(7,\)", panda.rnea, np.zeros(6), np.zeros(6), np.zeros(6))
    _raises("same shape", panda.rnea, Z7, np.zeros((2, 7)), Z7)
    _raises("expected shape", panda.mass_matrix, np.zeros((2, 3, 7)))
    _raises("expected shape", panda.link_pose, np.zeros(8), 0)
    _raises(r"expected shape \(3,\)", panda.point_jacobian, Z7, 0, [0.0, 0.0])
    est = tc.ContactEstimator(panda, {})
    _raises("expected 7 values", est.step, Z7, Z7, np.zeros(6))
    _raises("qdd", est.step, Z7, Z7, Z7, np.zeros(3))
    _raises("like Q", est.process, np.zeros((5, 7)), np.zeros((4, 7)), np.zeros((5, 7)))
    _raises(r"\(N, 7\)", est.process, np.zeros(7), np.zeros(7), np.zeros(7))
    _raises("like Q", tc.fit_contact, panda, 4, np.zeros((3, 7)), np.zeros((2, 7)))
    _raises("numbers", panda.rnea, "abc", Z7, Z7)
    _raises("numbers", panda.rnea, [[1, 2], [3]], Z7, Z7)


def test_lists_and_non_contiguous_arrays_work(panda: tc.Robot) -> None:
    q = np.linspace(-1, 1, 14)[::2]  # a strided view
    ref = panda.rnea(np.ascontiguousarray(q), Z7, Z7)
    np.testing.assert_array_equal(panda.rnea(q, Z7, Z7), ref)
    np.testing.assert_array_equal(panda.rnea(list(q), [0] * 7, [0] * 7), ref)


def test_unknown_links(panda: tc.Robot) -> None:
    _raises("unknown link 'nope'", panda.link_pose, Z7, "nope")
    _raises("unknown link", panda.point_jacobian, Z7, "nope", [0, 0, 0])
    _raises("out of range", panda.point_jacobian, Z7, 7, [0, 0, 0])
    _raises("out of range", panda.link_pose, Z7, -1)
    w = np.zeros((3, 7))
    _raises("unknown link", tc.fit_contact, panda, "panda_hand_x", w, w)
    _raises("out of range", tc.isolate_contact, panda, np.zeros((3, 7)), np.zeros((3, 7)), 9)
    _raises("link name", panda.contact_segment, 2.5)


def test_empty_window(panda: tc.Robot) -> None:
    _raises("empty window", tc.fit_contact, panda, 4, np.zeros((0, 7)), np.zeros((0, 7)))
    _raises("empty window", tc.isolate_contact, panda, np.zeros((0, 7)), np.zeros((0, 7)))


def test_bad_config(panda: tc.Robot) -> None:
    _raises("unknown key 'treshold'", tc.ContactEstimator, panda, {"treshold": 1.0})
    _raises("'observer'", tc.ContactEstimator, panda, {"observer": "kalman"})
    _raises("expected 7 values", tc.ContactEstimator, panda, {"W_tau": [1.0, 2.0]})
    _raises("threshold must be", tc.ContactEstimator, panda, {"threshold": -1.0})
    _raises("ewma_alpha", tc.ContactEstimator, panda, {"ewma_alpha": 0.0})
    _raises("N_on", tc.ContactEstimator, panda, {"N_on": 0})
    _raises("window", tc.ContactEstimator, panda, {"window": 0})
    _raises("f_max", tc.ContactEstimator, panda, {"F_max": 0.0})
    _raises("missing 'coulomb'", tc.ContactEstimator, panda, {"friction": {"viscous": 0.1}})
    _raises("f_max", tc.fit_contact, panda, 4, np.zeros((3, 7)), np.zeros((3, 7)), f_max=-1.0)
    _raises("grid", tc.fit_contact, panda, 4, np.zeros((3, 7)), np.zeros((3, 7)), grid=1)
    assert tc.ContactEstimator(panda, {}).config["window"] == 20  # {} is valid


BAD_URDFS = {
    "not xml": ("<robot name='x'><link", "cannot parse"),
    "two roots": (
        "<robot name='x'><link name='a'/><link name='b'/></robot>",
        "expected one root link",
    ),
    "two parents": (
        "<robot name='x'><link name='a'/><link name='b'/><link name='c'/>"
        "<joint name='j1' type='revolute'><parent link='a'/><child link='c'/><axis xyz='0 0 1'/>"
        "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint>"
        "<joint name='j2' type='revolute'><parent link='b'/><child link='c'/><axis xyz='0 0 1'/>"
        "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>",
        "more than one parent",
    ),
    "unknown link": (
        "<robot name='x'><link name='a'/>"
        "<joint name='j1' type='fixed'><parent link='a'/><child link='zz'/></joint></robot>",
        "unknown child link",
    ),
    "floating": (
        "<robot name='x'><link name='a'/><link name='b'/>"
        "<joint name='j1' type='floating'><parent link='a'/><child link='b'/></joint></robot>",
        "only revolute",
    ),
    "no movable joints": (
        "<robot name='x'><link name='a'/><link name='b'/>"
        "<joint name='j1' type='fixed'><parent link='a'/><child link='b'/></joint></robot>",
        "no movable joints",
    ),
    "zero axis": (
        "<robot name='x'><link name='a'/><link name='b'/>"
        "<joint name='j1' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 0'/>"
        "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>",
        "zero or invalid axis",
    ),
    "loop": (
        "<robot name='x'><link name='r'/><link name='a'/><link name='b'/>"
        "<joint name='j1' type='fixed'><parent link='a'/><child link='b'/></joint>"
        "<joint name='j2' type='fixed'><parent link='b'/><child link='a'/></joint></robot>",
        "one root|loop",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_malformed_or_non_serial_urdf(case: str, tmp_path: Path) -> None:
    text, match = BAD_URDFS[case]
    _raises(match, tc.Robot.from_urdf_string, text)
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    _raises(match, tc.Robot.from_urdf, path)


def test_urdf_file_problems(tmp_path: Path) -> None:
    _raises("cannot read", tc.Robot.from_urdf, tmp_path / "missing.urdf")
    path = tmp_path / "arm6.urdf"
    path.write_text(ARM6)
    _raises("unknown joint 'j9'", tc.Robot.from_urdf, path, joints=["j1", "j9"])
    _raises("not next along the chain", tc.Robot.from_urdf, path, joints=["j2", "j1"])
    _raises("fixed", tc.Robot.from_urdf, path, joints=["tool_fixed"])
    _raises("listed twice", tc.Robot.from_urdf, path, joints=["j1", "j1"])
    bad_file = tmp_path / "arm6.tatic.json"
    bad_file.write_text('{"schema": "tatic.robot/1", "contact": {"l9": {"a": [0,0,0], '
                        '"b": [0,0,1], "radius": 0.1}}}')
    _raises("unknown link 'l9'", tc.Robot.from_urdf, path)
    bad_file.write_text('{"schema": "other/2"}')
    _raises("schema", tc.Robot.from_urdf, path)
    bad_file.write_text("{not json")
    _raises("robot file", tc.Robot.from_urdf, path)


def test_random_garbage_never_panics(panda: tc.Robot) -> None:
    rng = np.random.default_rng(0)
    values = [None, 3, "x", [], {}, np.zeros((0,)), np.zeros((7, 7, 7)), rng.normal(size=7) * 1e300]
    est = tc.ContactEstimator(panda, {})
    for a in values:
        for fn in (
            lambda a: panda.rnea(a, Z7, Z7),
            lambda a: panda.link_pose(a, 0),
            lambda a: est.step(a, Z7, Z7),
            lambda a: tc.fit_contact(panda, 3, a, a),
        ):
            try:
                fn(a)
            except (ValueError, TypeError):
                pass
