"""Wire formats: the binary state record, commands and intent events against their schemas."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tatic.protocol import SCHEMAS, wire


def _schema(name: str) -> dict:
    return json.loads((SCHEMAS / f"{name}.schema.json").read_text())


def _jsonschema():
    return pytest.importorskip("jsonschema")


def test_state_record_layout_is_the_documented_one():
    assert wire.STATE_SIZE == 320
    assert wire.STATE_DTYPE.fields["q"][1] == 32
    assert wire.STATE_DTYPE.fields["quat_ee"][1] == 288
    rec = wire.empty_states(1)
    raw = wire.encode_state(rec)
    # Little-endian magic "TTS1" as documented, so a C or Rust driver can write it directly.
    assert raw[:4] == b"TTS1" and int.from_bytes(raw[4:6], "little") == 1


def test_decode_is_one_vectorized_call_and_roundtrips():
    rec = wire.empty_states(20)
    rec["seq"] = np.arange(20) + 5
    rec["stamp"] = np.arange(20) * 1e-3
    rec["q"] = np.random.default_rng(0).normal(size=(20, 7))
    out = wire.decode_state(wire.encode_state(rec))
    assert out.shape == (20,) and np.array_equal(out["q"], rec["q"])
    assert np.array_equal(out["seq"], rec["seq"])
    assert wire.valid_mask(out).all()


def test_bad_records_are_flagged_per_record():
    rec = wire.empty_states(4)
    rec["q"][1, 3] = np.nan
    rec["magic"][2] = 0
    rec["tau"][3, 0] = np.inf
    ok = wire.valid_mask(wire.decode_state(wire.encode_state(rec)))
    assert ok.tolist() == [True, False, False, False]
    with pytest.raises(wire.DecodeError):
        wire.decode_state(b"\x00" * (wire.STATE_SIZE + 3))
    with pytest.raises(wire.DecodeError):
        wire.decode_state(b"")


def test_commands_follow_the_schema_and_the_robot_parser_rejects_junk():
    jsonschema = _jsonschema()
    schema = _schema("command")
    from tatic.adapt import AdaptConfig, arc_path

    path = arc_path(3, np.zeros(3) + 0.3, np.array([0.4, 0.2, 0.3]), np.array([0, 1, 0, 0.0]),
                    2, AdaptConfig())
    msgs = [wire.command("path", 0, 1.0, "arm0", **{k: v for k, v in path.to_command().items()
                                                    if k != "kind"}),
            wire.command("speed", 1, 1.0, "arm0", scale=0.5),
            wire.command("hold", 2, 1.0, "arm0", reason="stop"),
            wire.command("resume", 3, 1.0, "arm0"),
            wire.command("heartbeat", 4, 1.0, "arm0", ack=17)]
    for m in msgs:
        data = wire.dumps(m)
        jsonschema.validate(json.loads(data), schema)
        parsed = wire.parse_command(data)
        assert parsed is not None and parsed["kind"] == m["kind"]
    bad = [b"not json", b"{}", json.dumps({**json.loads(wire.dumps(msgs[1])), "scale": 3.0}),
           json.dumps({**json.loads(wire.dumps(msgs[0])), "p": [[0, 0]]}),
           json.dumps({**json.loads(wire.dumps(msgs[0])), "sigma": [0.5] * 101})]
    for b in bad:
        assert wire.parse_command(b) is None


def test_intent_event_matches_design_schema():
    jsonschema = _jsonschema()
    ev = wire.intent_event(robot="arm0", seq=3, stamp=12.345, phase="commit", operator="guide",
                           probs=np.array([0.93, 0.04, 0.01, 0.01, 0.01]),
                           params={"direction": [0.0, 1.0, 0.0], "magnitude": 0.04},
                           contact={"link": "panda_link5", "link_index": 4, "s": 0.4,
                                    "force": [0.0, 12.0, 0.0], "point": [0.5, 0.1, 0.6]},
                           query=0, latency_ms=1.8)
    doc = json.loads(wire.dumps(ev))
    jsonschema.validate(doc, _schema("intent"))
    assert doc["confidence"] == 0.93 and doc["params"]["target"] is None
    doc["phase"] = "maybe"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, _schema("intent"))
    # NaN never reaches the wire: JSON has no NaN.
    ev["latency_ms"] = float("nan")
    assert json.loads(wire.dumps(ev))["latency_ms"] is None
