"""The examples carry their own copy of the wire formats (they import no tatic): check each copy
against `tatic.protocol`, so a change to the protocol cannot leave them silently wrong."""

from __future__ import annotations

import ast
import importlib.util
import json
import re
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from tatic.protocol import SCHEMAS, wire

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
# struct code -> the numpy dtype tatic.protocol writes for it (little-endian, packed)
CODES = {"I": "<u4", "H": "<u2", "Q": "<u8", "i": "<i4", "d": "<f8"}


def _example(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def reader() -> ModuleType:
    return _example("state_reader")


def test_state_reader_layout_is_the_protocols(reader: ModuleType) -> None:
    dt = wire.STATE_DTYPE
    assert [f[0] for f in reader.FIELDS] == list(dt.names), "field order"
    offset = 0
    for name, code, n in reader.FIELDS:
        base, off = dt.fields[name][0], dt.fields[name][1]
        assert off == offset, f"{name}: offset {offset} in the example, {off} in the protocol"
        shape = base.shape or ()
        assert n == int(np.prod(shape)), f"{name}: count"
        assert np.dtype(CODES[code]) == (base.base if shape else base), f"{name}: type"
        offset += n * np.dtype(CODES[code]).itemsize
    assert offset == reader.RECORD.size == wire.STATE_SIZE
    assert reader.MAGIC == wire.STATE_MAGIC
    assert dict(reader.FLAG_NAMES) == {wire.FLAG_HOLD: "hold", wire.FLAG_WATCHDOG: "watchdog",
                                       wire.FLAG_MOVING: "moving",
                                       wire.FLAG_LOCKSTEP: "lockstep"}


def _records(n: int, rng: np.random.Generator) -> np.ndarray:
    rec = wire.empty_states(n)
    rec["seq"] = np.arange(7, 7 + n)
    rec["stamp"] = 0.001 * np.arange(n) + 12.5
    rec["flags"] = rng.integers(0, 16, n)
    rec["segment"] = rng.integers(-1, 5, n)
    for name in ("q", "qd", "tau", "x_ref", "v_ref", "p_ee", "quat_ee"):
        rec[name] = rng.normal(size=rec[name].shape)
    rec["sigma"], rec["speed"] = rng.uniform(0, 1, n), rng.uniform(0.2, 1, n)
    return rec


def test_state_reader_decodes_what_the_protocol_encodes(reader: ModuleType,
                                                        rng: np.random.Generator) -> None:
    rec = _records(5, rng)
    got = reader.decode(wire.encode_state(rec))
    assert len(got) == 5
    for i, r in enumerate(got):
        for name in wire.STATE_DTYPE.names:
            np.testing.assert_array_equal(np.asarray(r[name]), rec[name][i], err_msg=name)
    with pytest.raises(ValueError):
        reader.decode(wire.encode_state(rec)[:-1])


def test_a_record_packed_from_the_copy_passes_the_protocols_checks(
        reader: ModuleType, rng: np.random.Generator) -> None:
    # What a driver that copied the example's layout would write.
    rec = _records(3, rng)
    packed = b"".join(reader.RECORD.pack(*(v for name in wire.STATE_DTYPE.names
                                           for v in np.atleast_1d(rec[name][i]).tolist()))
                      for i in range(3))
    back = wire.decode_state(packed)
    assert wire.valid_mask(back).all()
    assert back.tobytes() == rec.tobytes()


def test_intent_subscriber_reads_only_required_fields() -> None:
    # It indexes events with ev[...]: every such key must be one the schema requires.
    schema = json.loads((SCHEMAS / "intent.schema.json").read_text())
    tree = ast.parse((EXAMPLES / "intent_subscriber.py").read_text())
    keys = {node.slice.value for node in ast.walk(tree)
            if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name)
            and node.value.id == "ev" and isinstance(node.slice, ast.Constant)}
    assert {"seq", "stamp", "phase", "operator"} <= keys
    assert keys <= set(schema["required"]), keys - set(schema["required"])
    assert "tatic/{robot}/intent" in (EXAMPLES / "intent_subscriber.py").read_text()


def test_state_reader_receives_a_robots_stream_over_zenoh(rng: np.random.Generator) -> None:
    # The example as a user runs it: it listens, a robot connects and publishes tatic.state/1.
    import subprocess
    import sys
    import threading

    from tatic.protocol.net import endpoint, free_port, open_session

    ep = endpoint(free_port())
    proc = subprocess.Popen([sys.executable, str(EXAMPLES / "state_reader.py"), ep, "arm7"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    killer = threading.Timer(30.0, proc.kill)  # a reader that never prints fails, not hangs
    killer.start()
    stop = threading.Event()
    rec = _records(20, rng)
    rec["flags"] = wire.FLAG_HOLD | wire.FLAG_LOCKSTEP
    try:
        assert proc.stdout is not None
        assert "listening for tatic/arm7/state" in proc.stdout.readline()
        z = open_session(connect=[ep])

        def robot() -> None:
            pub = z.declare_publisher("tatic/arm7/state")
            block = rec.copy()
            while not stop.wait(0.02):  # one lockstep message every 20 ms
                pub.put(wire.encode_state(block))
                block["seq"] += 20
                block["stamp"] += 0.02

        th = threading.Thread(target=robot, daemon=True)
        th.start()
        line = proc.stdout.readline()
        stop.set()
        th.join(timeout=5)
        z.close()
    finally:
        killer.cancel()
        proc.kill()
        proc.wait(timeout=10)
    m = re.search(r"(\d+) samples  seq=(\d+) t=([\d.]+)s flags=(\S+) q=\[(.*?)\]", line)
    assert m, line
    assert int(m[1]) % 20 == 0 and (int(m[2]) - int(rec["seq"][-1])) % 20 == 0, line
    assert m[4] == "hold,lockstep", line
    assert m[5] == " ".join(f"{x:+.3f}" for x in rec["q"][-1]), line
