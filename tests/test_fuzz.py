"""Fuzz harnesses (hypothesis), bounded for CI: the state decoder and the daemon's whole
per-message path, the task and command parsers, and the estimator config. Each property is
"never anything but the documented outcome": a value or the one documented error, never
another exception, never a panic across the FFI boundary.

Longer runs: `TATIC_FUZZ_EXAMPLES=20000 python3 -m pytest -q tests/test_fuzz.py` (see
docs/reliability.md). Inputs that once found a bug are replayed from tests/data/fuzz_corpus/.
"""

from __future__ import annotations

import base64
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from tatic.errors import TaticError  # noqa: E402
from tatic.planner import Task  # noqa: E402
from tatic.protocol import wire  # noqa: E402
from tatic.sim.robot.scenario import load_scenario  # noqa: E402

N = int(os.environ.get("TATIC_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=N, deadline=None, derandomize="TATIC_FUZZ_EXAMPLES" not in os.environ,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
CORPUS = Path(__file__).parent / "data" / "fuzz_corpus"

JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=10), inner,
                                                                 max_size=6),
    max_leaves=30)


def _corpus(kind: str) -> list[bytes]:
    path = CORPUS / f"{kind}.jsonl"
    if not path.is_file():
        return []
    return [base64.b64decode(json.loads(line)["b64"]) for line in path.read_text().splitlines()
            if line.strip()]


def _mutate(base: dict[str, Any], key: str, value: Any) -> dict[str, Any]:
    out = json.loads(json.dumps(base))
    out[key] = value
    return out


# ---------------------------------------------------------------------- command parser
def _valid_commands() -> list[dict[str, Any]]:
    from tatic.adapt import AdaptConfig, arc_path

    path = arc_path(3, np.zeros(3) + 0.3, np.array([0.4, 0.2, 0.3]), np.array([0, 1, 0, 0.0]),
                    2, AdaptConfig())
    body = {k: v for k, v in path.to_command().items() if k != "kind"}
    body["keep_out"] = [{"centre": [0.5, 0.0, 0.2], "radius": 0.1}]
    return [json.loads(wire.dumps(m)) for m in (
        wire.command("path", 0, 1.0, "arm0", **body),
        wire.command("speed", 1, 1.0, "arm0", scale=0.5),
        wire.command("hold", 2, 1.0, "arm0", reason="stop"),
        wire.command("resume", 3, 1.0, "arm0", reason="taps", explicit=True),
        wire.command("heartbeat", 4, 1.0, "arm0", ack=17, hold=False))]


COMMANDS = _valid_commands()


def _check_command(msg: dict[str, Any] | None) -> None:
    """What the robot acts on is always well-formed (the parser is the robot's only guard)."""
    if msg is None:
        return
    assert msg["kind"] in wire.COMMAND_KINDS and isinstance(msg["seq"], int)
    assert math.isfinite(msg["stamp"])
    if msg["kind"] == "path":
        sig, t, p, quat = msg["sigma"], msg["t"], msg["p"], msg["quat"]
        n = sig.shape[0]
        assert sig.ndim == 1 and n >= 2 and t.shape == (n,) and p.shape == (n, 3)
        assert np.all(np.diff(sig) > 0) and 0 <= sig[0] and sig[-1] <= 1
        assert np.all(np.diff(t) >= 0) and t[0] >= 0
        assert np.all(np.isfinite(p)) and np.abs(p).max() <= wire.MAX_ABS_POSITION
        assert quat.shape == (4,) and abs(np.linalg.norm(quat) - 1.0) < 1e-9
        assert isinstance(msg["segment"], int) and 0 <= msg["segment"] <= wire.INT32_MAX
        assert isinstance(msg["goal"], int) and -1 <= msg["goal"] <= wire.INT32_MAX
        for c, r in msg["keep_out"]:
            assert c.shape == (3,) and np.all(np.isfinite(c)) and 0 < r < 2
    if msg["kind"] == "speed":
        assert 0.0 <= msg["scale"] <= 1.0
    if msg["kind"] == "heartbeat":
        assert isinstance(msg.get("ack", 0), int) and not isinstance(msg.get("ack"), bool)


def test_valid_commands_parse() -> None:
    for m in COMMANDS:
        parsed = wire.parse_command(json.dumps(m))
        assert parsed is not None
        _check_command(parsed)


@FUZZ
@given(st.binary(max_size=2000))
def test_command_parser_any_bytes(data: bytes) -> None:
    _check_command(wire.parse_command(data))


@FUZZ
@given(st.sampled_from(range(len(COMMANDS))), st.sampled_from(
    ["schema", "kind", "seq", "stamp", "segment", "goal", "sigma", "t", "p", "quat", "keep_out",
     "scale", "ack", "hold"]), JSON)
def test_command_parser_one_field_wrong(i: int, key: str, value: Any) -> None:
    doc = json.dumps(_mutate(COMMANDS[i], key, value))
    _check_command(wire.parse_command(doc))


@FUZZ
@given(st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0,
                         max_size=4), min_size=0, max_size=6), st.sampled_from(["p", "sigma",
                                                                                "t", "quat"]))
def test_command_parser_path_arrays(arr: list[list[float]], key: str) -> None:
    value: Any = arr if key == "p" else [x[0] if x else 0.0 for x in arr]
    _check_command(wire.parse_command(json.dumps(_mutate(COMMANDS[0], key, value))))


def test_command_corpus() -> None:
    data = _corpus("command")
    assert data  # the corpus is there (a renamed file would make this test vacuous)
    for d in data:
        _check_command(wire.parse_command(d))


@pytest.fixture(scope="module")
def robot_scene():
    from tatic.sim.config import load_config
    from tatic.sim.scene import build_scene

    return build_scene(load_config())


def _run_on_robot(scene: Any, msg: dict[str, Any] | None) -> None:
    """What the parser accepts, the robot can act on: `tatic sim`'s executor applies it and
    ticks, and the tick's state record (int32 segment, finite references) can be written."""
    if msg is None:
        return
    from tatic.sim.robot.executor import Executor, ExecutorConfig
    from tatic.sim.scene import READY_Q

    ex = Executor(scene, READY_Q, 0.001, ExecutorConfig())
    ex.apply(msg)
    for _ in range(3):
        ex.step()
    rec = wire.empty_states(1)
    rec[0]["segment"] = ex.segment
    rec[0]["x_ref"], rec[0]["v_ref"] = ex.x_ref, ex.v_ref
    rec[0]["sigma"], rec[0]["speed"] = ex.sigma, ex.speed
    assert np.all(np.isfinite(ex.q_ref)) and np.all(ex.q_ref >= ex.lo - 1e-12) \
        and np.all(ex.q_ref <= ex.hi + 1e-12)
    assert bool(wire.valid_mask(rec)[0])


@FUZZ
@given(st.sampled_from(range(len(COMMANDS))), st.sampled_from(
    ["segment", "goal", "sigma", "t", "p", "quat", "keep_out", "scale"]), JSON)
def test_an_accepted_command_runs_on_the_robot(robot_scene, i: int, key: str,
                                               value: Any) -> None:
    _run_on_robot(robot_scene, wire.parse_command(json.dumps(_mutate(COMMANDS[i], key, value))))


def test_command_corpus_runs_on_the_robot(robot_scene) -> None:
    for d in _corpus("command"):
        _run_on_robot(robot_scene, wire.parse_command(d))


# ---------------------------------------------------------------------- task parser
TASK = load_scenario().task_message()


def _parse_task(data: Any) -> None:
    try:
        task = Task.from_json(data)
    except TaticError:
        return
    assert len(task.components) >= 2 and task.hw_radius > 0
    assert all(np.all(np.isfinite(c.position)) for c in task.components)


@FUZZ
@given(st.binary(max_size=2000))
def test_task_parser_any_bytes(data: bytes) -> None:
    try:
        _parse_task(data)
    except UnicodeDecodeError:
        pass  # the daemon counts these as task drops (tests/test_robustness.py)


@FUZZ
@given(st.sampled_from(sorted(TASK)), JSON)
def test_task_parser_one_field_wrong(key: str, value: Any) -> None:
    _parse_task(_mutate(TASK, key, value))


@FUZZ
@given(st.sampled_from(["position", "yaw", "name"]), JSON, st.integers(0, 1))
def test_task_parser_component_wrong(key: str, value: Any, i: int) -> None:
    doc = json.loads(json.dumps(TASK))
    doc["components"][i][key] = value
    _parse_task(doc)


@FUZZ
@given(st.sampled_from(["centre", "radius", "pole"]), JSON)
def test_task_parser_hw_wrong(key: str, value: Any) -> None:
    doc = json.loads(json.dumps(TASK))
    doc["hw"][key] = value
    _parse_task(doc)


def test_task_corpus() -> None:
    for data in _corpus("task"):
        try:
            _parse_task(data)
        except UnicodeDecodeError:
            pass


# ---------------------------------------------------------------------- state path
def test_state_decoder_any_bytes_and_sizes() -> None:
    rng = np.random.default_rng(0)
    for n in [0, 1, 319, 320, 321, 640, 4096]:
        data = rng.bytes(n)
        try:
            rec = wire.decode_state(data)
        except wire.DecodeError:
            assert n % wire.STATE_SIZE or n == 0
            continue
        header, ok = wire.check(rec)
        assert header.shape == ok.shape == (n // wire.STATE_SIZE,)


FLOATS = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [0.0, -0.0, 1e-300, 5e-324, 1e300, -1e300, 1e9, 3.0])


@pytest.fixture(scope="module")
def inproc_daemon():
    """The daemon's worker path in this process (no Zenoh session): `_message` on bytes."""
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon

    d = Daemon(load_config(None, {"service": {"engine": "rule"}}))
    d.task = Task.from_json(TASK)
    sent: list[dict[str, Any]] = []
    d.send = lambda body: sent.append(dict(body))  # type: ignore[method-assign]
    d.sent = sent  # type: ignore[attr-defined]
    return d


FIELDS = ["q", "qd", "tau", "x_ref", "v_ref", "sigma", "speed", "p_ee", "quat_ee", "stamp"]


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(FIELDS), st.integers(0, 6), FLOATS), max_size=8),
       st.integers(1, 40), st.integers(-2, 3), st.integers(-1, 5), st.integers(0, 15))
def test_daemon_message_path_never_raises(inproc_daemon, edits, n: int, dseq: int, seg: int,
                                          flags: int) -> None:
    """Records with any field values (huge, tiny, non-finite), odd sequence numbers, segments
    and flags go through the whole worker path (checks, estimator, features, engine,
    adaptation) without an exception, and every command it emits parses on the robot."""
    from tatic.protocol.wire import FLAG_LOCKSTEP
    from tatic_core import Robot

    d = inproc_daemon
    if not hasattr(d, "_tau0"):
        from tatic import models

        q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
        d._q0, d._tau0 = q0, Robot.from_urdf(models.urdf_path("panda")).gravity_torque(q0)
        d._seq, d._t = 0, 0.0
    rec = wire.empty_states(n)
    rec["seq"] = d._seq + np.arange(n) * max(dseq, 0) + (dseq < 0) * dseq
    rec["stamp"] = d._t + 1e-3 * np.arange(n)
    rec["flags"] = flags | FLAG_LOCKSTEP
    rec["segment"] = seg
    rec["q"], rec["tau"] = d._q0, d._tau0
    rec["x_ref"] = rec["p_ee"] = [0.3, -0.4, 0.15]
    rec["quat_ee"] = [0.0, 1.0, 0.0, 0.0]
    for name, i, v in edits:
        col = rec[name]
        if col.ndim == 1:
            col[i % n] = v
        else:
            col[i % n, i % col.shape[1]] = v
    d._seq += n + 1
    d._t += 1e-3 * (n + 1)
    d.sent.clear()
    d._message(0.0, wire.encode_state(rec))
    for body in d.sent:
        body = dict(body)
        kind = body.pop("kind")
        msg = wire.command(kind, 0, 0.0, "arm0", **body)
        assert wire.parse_command(wire.dumps(msg)) is not None, msg


def test_state_corpus(inproc_daemon) -> None:
    for data in _corpus("state"):
        inproc_daemon._message(0.0, data)


# ---------------------------------------------------------------------- estimator config
EST_KEYS = ["observer", "dt", "qdd_cutoff_hz", "momentum_gain", "friction", "W_tau",
            "ewma_alpha", "threshold", "N_on", "N_off", "tau_th", "window", "F_max", "reg",
            "grid", "isolation", "isolation_margin", "max_gap", "bias_delay", "cone_angle_deg",
            "posterior_forget", "posterior_temperature", "surface_grid", "settle_windows",
            "fit_rule", "posterior_weights", "no_such_key"]
EST_VALUES = JSON | st.lists(FLOATS, min_size=7, max_size=7) | FLOATS | st.integers(-5, 100)


@FUZZ
@given(st.dictionaries(st.sampled_from(EST_KEYS), EST_VALUES, max_size=4))
def test_estimator_config_is_accepted_or_one_value_error(panda, cfg: dict[str, Any]) -> None:
    import tatic_core as tc

    try:
        est = tc.ContactEstimator(panda, cfg)
    except (ValueError, TypeError):
        return  # TypeError: a value of the wrong Python type (pyo3's extraction)
    # An accepted config must run: a few samples, finite outputs or ValueError.
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    tau = panda.gravity_torque(q)
    for k in range(30):
        r = est.step(q, np.zeros(7), tau, t=1e-3 * k)
        assert np.all(np.isfinite(np.asarray(r.tau_ext)))


def test_estimator_config_corpus(panda) -> None:
    """Configs that once panicked (or would allocate without bound) are a ValueError now."""
    import tatic_core as tc

    lines = (CORPUS / "estimator_config.jsonl").read_text().splitlines()
    for line in lines:
        cfg = json.loads(line)["config"]
        with pytest.raises(ValueError):
            tc.ContactEstimator(panda, cfg)


@FUZZ
@given(st.dictionaries(st.sampled_from(EST_KEYS), EST_VALUES, max_size=4))
def test_daemon_estimator_table_is_one_clear_error(cfg: dict[str, Any]) -> None:
    """The daemon's [estimator] table: accepted, or a TaticError (one line at start-up)."""
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon

    try:
        Daemon(load_config(None, {"service": {"engine": "rule"}, "estimator": cfg}))
    except TaticError:
        pass
