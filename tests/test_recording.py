"""Recordings: `tatic demo`'s demo.mcap holds every message under the prefix on
Foxglove-decodable channels, and `tatic replay` reproduces its intent stream from the recorded
state through the daemon's own pipeline (identical apart from latency_ms)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest

pytest.importorskip("mcap")
jsonschema = pytest.importorskip("jsonschema")

from tatic.daemon import wire  # noqa: E402
from tatic.daemon.demo import demo  # noqa: E402
from tatic.recording.mcap_file import RAW_STATE_ENCODING, McapRecorder, read  # noqa: E402
from tatic.recording.replay import compare, replay  # noqa: E402
from tatic.sim.robot.scenario import default_scenario_path  # noqa: E402

P = "tatic/arm0"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A real, short demo: the scenario's first two corrections (Guide, Yield)."""
    tmp = tmp_path_factory.mktemp("rec")
    text = default_scenario_path().read_text()
    cut = text.index('[[correction]]\noperator = "slow"')
    scen = tmp / "short.toml"
    scen.write_text(text[:cut])
    out = tmp / "demo"
    assert demo(str(scen), None, str(out), quiet=True, engine="rule") == 0
    return out


def test_demo_recording_has_every_channel_with_schemas(short_run) -> None:
    from mcap.reader import make_reader

    path = short_run / "demo.mcap"
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        schemas = summary.schemas
        decoded: Counter[str] = Counter()
        validators: dict[int, object] = {}
        for schema, ch, msg in reader.iter_messages():
            if ch.message_encoding == "json":
                # What Foxglove reads: the channel's JSON Schema describes every message.
                v = validators.get(schema.id)
                if v is None:
                    sch = json.loads(schema.data)
                    jsonschema.Draft202012Validator.check_schema(sch)
                    v = validators[schema.id] = jsonschema.Draft202012Validator(sch)
                v.validate(json.loads(msg.data))
                decoded[ch.topic] += 1
    for kind in ("state/json", "command", "intent", "contact", "task", "status"):
        ch = channels[f"{P}/{kind}"]
        assert ch.message_encoding == "json"
        assert schemas[ch.schema_id].encoding == "jsonschema"
        assert decoded[f"{P}/{kind}"] > 0, kind
    assert channels[f"{P}/state"].message_encoding == RAW_STATE_ENCODING
    # Every state record, in order, from the first: the raw channel is complete.
    raw = [m.data for m in read(path, [f"{P}/state"])]
    seqs = np.concatenate([wire.decode_state(d)["seq"] for d in raw])
    assert seqs[0] == 0 and np.all(np.diff(seqs) == 1)
    assert decoded[f"{P}/state/json"] == seqs.size
    events = [json.loads(x) for x in (short_run / "events.jsonl").read_text().splitlines()]
    rec = [json.loads(m.data) for m in read(path, [f"{P}/intent"])]
    assert rec == events and {e["phase"] for e in rec} >= {"commit", "release"}


def test_replay_reproduces_the_recorded_intent_stream(short_run) -> None:
    r = replay(short_run / "demo.mcap")
    assert r.model_id == "rule-baseline/1"  # the engine the recording names
    assert r.recorded and r.identical, r.mismatches
    assert [e["phase"] for e in r.replayed] == [e["phase"] for e in r.recorded]
    # Equal apart from the wall clock: every field, to the bit, including floats.
    for a, b in zip(r.recorded, r.replayed, strict=True):
        a.pop("latency_ms")
        b.pop("latency_ms")
        assert a == b


def test_replay_detects_a_different_config(short_run, tmp_path) -> None:
    cfg = tmp_path / "d.toml"
    cfg.write_text("[rule]\nmin_force = 3.0\nescape_cos = 0.95\n")
    r = replay(short_run / "demo.mcap", config=str(cfg))
    assert not r.identical


def test_compare_ignores_only_wall_clock_fields() -> None:
    a = [{"seq": 0, "stamp": 1.0, "latency_ms": 1.0, "confidence": 0.9}]
    assert compare(a, [dict(a[0], latency_ms=7.0)]) == []
    assert compare(a, [dict(a[0], confidence=0.9000000001)])
    assert compare(a, a + a)


def test_replay_cli_exit_codes(short_run, tmp_path) -> None:
    ok = subprocess.run([sys.executable, "-m", "tatic", "replay", str(short_run / "demo.mcap")],
                        capture_output=True, text=True)
    assert ok.returncode == 0 and "identical" in ok.stdout, ok.stdout + ok.stderr
    bad = subprocess.run([sys.executable, "-m", "tatic", "replay", str(tmp_path / "none.mcap")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert "Traceback" not in bad.stderr


def test_recorder_writes_a_bad_state_message_raw_only(tmp_path) -> None:
    rec = McapRecorder(tmp_path / "x.mcap", P)
    good = wire.empty_states(3)
    good["seq"] = [0, 1, 2]
    rec.write(f"{P}/state", wire.encode_state(good))
    rec.write(f"{P}/state", b"\x00" * 7)  # malformed: kept raw (the daemon counts these)
    rec.write(f"{P}/other", b'{"a":1}')
    rec.close()
    c = Counter(m.topic for m in read(tmp_path / "x.mcap"))
    assert c == {f"{P}/state": 2, f"{P}/state/json": 3, f"{P}/other": 1}
