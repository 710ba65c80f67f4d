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

from tatic.protocol import wire  # noqa: E402
from tatic.record.mcap_file import RAW_STATE_ENCODING, McapRecorder, read  # noqa: E402
from tatic.record.replay import compare, replay  # noqa: E402

P = "tatic/arm0"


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
        for k in ("latency_ms", "stream"):
            a.pop(k)
            b.pop(k)
        assert a == b


def test_replay_detects_a_different_config(short_run, tmp_path) -> None:
    cfg = tmp_path / "d.toml"
    cfg.write_text("[rule]\nmin_force = 3.0\nescape_cos = 0.95\n")
    r = replay(short_run / "demo.mcap", config=str(cfg))
    assert not r.identical


def _fresh_daemon(ep: str):
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon

    d = Daemon(load_config(None, {"service": {"engine": "rule"}, "network": {"listen": [ep]}}))
    d.start()
    return d


@pytest.mark.parametrize("pace", ["lockstep", "realtime"])
def test_replay_into_a_running_daemon_reproduces_the_stream(short_run, pace) -> None:
    """`tatic replay --connect`: the recorded task and state, put on the daemon's keys over
    Zenoh as the robot put them, into a freshly started daemon with the recorded engine. In
    lockstep (every message acknowledged) and at the recorded pace (here 4x faster, nothing
    waited for), its published intent stream is the recorded one, and it processed every
    recorded record once."""
    from tatic.protocol.net import endpoint, free_port
    from tatic.record.live import live_replay

    path = short_run / "demo.mcap"
    ep = endpoint(free_port())
    d = _fresh_daemon(ep)
    try:
        r = live_replay(path, [], [ep], pace=pace, speed=4.0, timeout_s=30.0)
        counters = d.status()["counters"]
    finally:
        d.stop()
    assert r.fresh and r.model_id == "rule-baseline/1" and r.unacked == 0
    assert r.recorded and r.identical, r.mismatches
    assert [e["seq"] for e in r.replayed] == [e["seq"] for e in r.recorded]
    n_rec = sum(len(wire.decode_state(m.data)) for m in read(path, [f"{P}/state"]))
    assert counters["processed"] == n_rec and counters["queue_drops"] == 0


def test_a_realtime_recording_replays_at_its_pace(tmp_path) -> None:
    """A realtime robot's records carry no lockstep flag: the daemon acknowledges none of them
    and holds on wall-clock staleness, so `auto` sends them at their recorded pace, and an
    explicit lockstep is refused before anything is sent."""
    from tatic.errors import TaticError
    from tatic.protocol.net import endpoint, free_port
    from tatic.record.live import live_replay

    path = tmp_path / "rt.mcap"
    rec = McapRecorder(path, P)
    for k in range(10):
        recs = wire.empty_states(5)
        recs["seq"] = np.arange(5 * k, 5 * k + 5)
        recs["stamp"] = 0.001 * (recs["seq"] + 1)
        rec.write(f"{P}/state", wire.encode_state(recs))
    rec.close()
    with pytest.raises(TaticError, match="--pace realtime"):
        live_replay(path, [], [endpoint(free_port())], pace="lockstep", timeout_s=1.0)
    ep = endpoint(free_port())
    d = _fresh_daemon(ep)
    try:
        r = live_replay(path, [], [ep], timeout_s=20.0, quiet_s=0.2)
        processed = d.status()["counters"]["processed"]
    finally:
        d.stop()
    assert r.pace == "realtime" and r.states == 10 and r.identical
    assert processed == 50


def test_replay_into_a_daemon_cli(short_run, tmp_path) -> None:
    """The CLI into a `tatic daemon` process: exit 0 when the stream is reproduced, 1 when the
    daemon runs another engine (its commits differ), one line when no daemon answers."""
    from tatic.protocol.net import endpoint, free_port

    def daemon(ep: str, engine: str) -> subprocess.Popen[str]:
        return subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--listen", ep,
                                 "--engine", engine], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, text=True)

    def replay_cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "tatic", "replay",
                               str(short_run / "demo.mcap"), *args], capture_output=True,
                              text=True, timeout=300)

    runs = {}
    for engine in ("rule", "model"):
        ep = endpoint(free_port())
        proc = daemon(ep, engine)
        try:
            runs[engine] = replay_cli("--connect", ep, "--timeout", "60",
                                      "--events", str(tmp_path / f"{engine}.jsonl"))
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    ok, other = runs["rule"], runs["model"]
    assert ok.returncode == 0 and "identical" in ok.stdout, ok.stdout + ok.stderr
    assert "the recording's daemon ran engine rule" in ok.stdout
    assert other.returncode == 1 and "DIFFERENT" in other.stdout, other.stdout + other.stderr
    rec = [json.loads(m.data) for m in read(short_run / "demo.mcap", [f"{P}/intent"])]
    got = [json.loads(x) for x in (tmp_path / "rule.jsonl").read_text().splitlines()]
    assert compare(rec, got) == []
    none = replay_cli("--connect", endpoint(free_port()), "--timeout", "2")
    assert none.returncode == 2 and len(none.stderr.strip().splitlines()) == 1, none.stderr
    assert "no daemon answered" in none.stderr
    mixed = replay_cli("--connect", endpoint(free_port()), "--engine", "rule")
    assert mixed.returncode == 2 and "--engine" in mixed.stderr, mixed.stderr


def test_compare_ignores_only_wall_clock_fields() -> None:
    a = [{"seq": 0, "stamp": 1.0, "latency_ms": 1.0, "confidence": 0.9, "stream": "ab"}]
    assert compare(a, [dict(a[0], latency_ms=7.0, stream="cd")]) == []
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


def test_runtime_profile_replays_in_a_fresh_venv(short_run, tmp_path) -> None:
    """`pip install .`'s dependencies alone (no simulator, no torch) run the daemon with the
    shipped model and replay a recording, offline and through a `tatic daemon` process, in a
    venv that sees nothing of this environment."""
    import os
    import shutil
    import tomllib
    from pathlib import Path

    import tatic
    import tatic_core

    root = Path(__file__).resolve().parents[1]
    deps = tomllib.loads((root / "pyproject.toml").read_text())["project"]["dependencies"]
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    py = str(venv / "bin" / "python")
    r = subprocess.run([py, "-m", "pip", "install", "-q", "--disable-pip-version-check", *deps],
                       capture_output=True, text=True, timeout=900)
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or ["?"])[-1]
        pytest.skip(f"cannot install the runtime dependencies from PyPI here: {last}")
    # tatic and tatic_core as built here, copied alone (pip install . would rebuild the Rust).
    pkgs = tmp_path / "pkgs"
    for mod in (tatic, tatic_core):
        src = Path(mod.__file__).resolve().parent
        shutil.copytree(src, pkgs / src.name, ignore=shutil.ignore_patterns("__pycache__"))
    env = {"PATH": os.environ.get("PATH", ""), "PYTHONPATH": str(pkgs), "HOME": str(tmp_path),
           "PYTHONNOUSERSITE": "1"}

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([py, *args], capture_output=True, text=True, env=env,
                              cwd=tmp_path, timeout=300)

    absent = run("-c", "import importlib.util as u; print([m for m in ('torch', 'mujoco', "
                 "'matplotlib', 'h5py', 'sklearn') if u.find_spec(m)])")
    assert absent.returncode == 0 and absent.stdout.strip() == "[]", absent.stdout + absent.stderr
    model = run("-c", "from tatic.daemon.config import load_config; from tatic.daemon.service "
                "import Daemon; d = Daemon(load_config(None, {})); "
                "print(d.engine.model_id, len(d.degraded))")
    from tatic.intent import load

    assert model.returncode == 0, model.stderr
    assert model.stdout.split()[0] == load().model_id  # the shipped default engine
    assert model.stdout.split()[1] == "0"  # the shipped model, not degraded to the rule
    rep = run("-m", "tatic", "replay", str(short_run / "demo.mcap"))
    assert rep.returncode == 0 and "identical" in rep.stdout, rep.stdout + rep.stderr
    # ... and through a `tatic daemon` process of the runtime profile, fed over Zenoh.
    from tatic.protocol.net import endpoint, free_port

    ep = endpoint(free_port())
    daemon = subprocess.Popen([py, "-m", "tatic", "daemon", "--listen", ep, "--engine", "rule"],
                              env=env, cwd=tmp_path, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    try:
        live = run("-m", "tatic", "replay", str(short_run / "demo.mcap"), "--connect", ep,
                   "--timeout", "60")
    finally:
        daemon.terminate()
        _, err = daemon.communicate(timeout=30)
    assert live.returncode == 0 and "identical" in live.stdout, live.stdout + live.stderr
    assert daemon.returncode == 0, err
    demo_cmd = run("-m", "tatic", "demo", "--out", str(tmp_path / "d"))
    assert demo_cmd.returncode == 2 and "'sim' extra" in demo_cmd.stderr


def test_daemon_ros2_topics_of_a_replayed_demo(short_run) -> None:
    """A daemon with `[ros2] enabled = true`, fed the demo's recorded state: its ROS 2 topics,
    received by a plain Zenoh subscriber, carry the same intent JSON and one WrenchStamped per
    contact message (PointStamped where a link was isolated)."""
    import threading
    import time

    pytest.importorskip("rosbags")
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon
    from tatic.protocol.net import endpoint, free_port, open_session
    from tatic.record.mcap_file import read_metadata
    from tatic.ros2 import messages

    path = short_run / "demo.mcap"
    assert read_metadata(path)["engine"] == "rule"
    ep = endpoint(free_port())
    cfg = load_config(None, {"service": {"engine": "rule"}, "network": {"listen": [ep]},
                             "ros2": {"enabled": True, "status_period_s": 0.0}})
    d = Daemon(cfg)
    d.start()
    lis = open_session(connect=[ep])
    got: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def on(s) -> None:
        with lock:
            got.append((str(s.key_expr), s.payload.to_bytes()))

    sub = lis.declare_subscriber("0/tatic/arm0/**", on)
    try:
        time.sleep(0.5)
        for m in read(path, [f"{P}/task", f"{P}/state"]):
            (d.feed_state if m.topic.endswith("/state") else d.feed_task)(m.data)
        events = [json.loads(m.data) for m in read(path, [f"{P}/intent"])]
        contacts = [json.loads(m.data) for m in read(path, [f"{P}/contact"])]
        n_pts = sum(c["point"] is not None for c in contacts)
        want = len(events) + len(contacts) + n_pts
        deadline = time.monotonic() + 20
        while len(got) < want and time.monotonic() < deadline:
            time.sleep(0.05)
        with lock:
            by = {p.fq_name: [v for k, v in got if k == p.key] for p in d.ros2.node.publishers}
        ns = "/tatic/arm0/"
        ros_events = [json.loads(messages.decode(b, messages.STRING).data)
                      for b in by[ns + "intent"]]
        assert len(ros_events) == len(events)
        for a, b in zip(events, ros_events, strict=True):
            for k in ("latency_ms", "stream"):
                a.pop(k)
                b.pop(k)
            assert a == b
        wrenches = [messages.decode(b, messages.WRENCH_STAMPED) for b in by[ns + "contact/wrench"]]
        assert len(wrenches) == len(contacts)
        for c, w in zip(contacts, wrenches, strict=True):
            f = w.wrench.force
            assert [f.x, f.y, f.z] == c["force"]
            assert abs(w.header.stamp.sec + 1e-9 * w.header.stamp.nanosec - c["stamp"]) < 1e-9
        assert len(by[ns + "contact/point"]) == n_pts > 0
    finally:
        sub.undeclare()
        lis.close()
        d.stop()


def test_record_cli_records_a_live_session(short_run, tmp_path) -> None:
    """`tatic record` as its own process, beside a daemon and a robot (the docs' recipe): the
    robot's state and task, the daemon's commands and its polled status all land in the file."""
    import time

    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon
    from tatic.protocol.net import endpoint, free_port, open_session

    ep_d, ep_r = endpoint(free_port()), endpoint(free_port())
    d = Daemon(load_config(None, {"service": {"engine": "rule"},
                                  "network": {"listen": [ep_d]}}))
    d.start()
    out = tmp_path / "run.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "tatic", "record", "--connect", ep_d,
                             "--listen", ep_r, "--out", str(out), "--duration", "8",
                             "--status-period", "0.5"], stdout=subprocess.PIPE, text=True)
    robot = None
    try:
        assert proc.stdout is not None
        assert "tatic record:" in proc.stdout.readline()  # subscribed and listening
        robot = open_session(connect=[ep_d, ep_r])
        time.sleep(1.0)
        msgs = list(read(short_run / "demo.mcap", [f"{P}/task", f"{P}/state"]))[:200]
        for m in msgs:
            robot.put(m.topic, m.data)
            time.sleep(0.002)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        if robot is not None:
            robot.close()
        d.stop()
    c = Counter(m.topic for m in read(out))
    assert c[f"{P}/state"] == sum(m.topic.endswith("/state") for m in msgs)
    assert c[f"{P}/task"] >= 1 and c[f"{P}/command"] > 0 and c[f"{P}/status"] >= 3
    raw = [m.data for m in read(out, [f"{P}/state"])]
    assert raw == [m.data for m in msgs if m.topic.endswith("/state")]  # in order, intact


def test_replay_score_rereads_the_recorded_pushes(short_run, tmp_path) -> None:
    """`tatic replay --score`: a demo run's pushes re-read offline, scored as the closed-loop
    judge scores commits; with the recorded engine it reads every push as the run did."""
    from tatic.record.rescore import rescore

    summary = json.loads((short_run / "summary.json").read_text())
    same = rescore([str(short_run)])
    assert same["corrections"] == len(summary["corrections"]) == 2
    assert [r["replayed"] for r in same["rows"]] == [r["recorded"] for r in same["rows"]]
    assert [r["recorded"] for r in same["rows"]] == [
        c["committed"] if c["phase"] == "commit" else ("uncertain" if c["committed"] else "none")
        for c in summary["corrections"]]
    assert same["commit_accuracy"]["value"] == pytest.approx(summary["commit_accuracy"])
    assert same["only_replayed_right"] == same["only_recorded_right"] == 0
    # The shipped config revises nothing: each push ends with its commit.
    assert [r["replayed_final"] for r in same["rows"]] == [r["replayed"] for r in same["rows"]]
    assert same["revisions"] == {"n": 0, "fixed": 0, "broke": 0}
    assert same["final_accuracy"]["k"] == same["commit_accuracy"]["k"]
    other = rescore([str(short_run / "demo.mcap")], engine="model")
    assert other["recorded_engine"] == summary["model_id"] != other["model_id"]
    assert [r["intended"] for r in other["rows"]] == ["guide", "yield"]
    out = tmp_path / "score"
    ok = subprocess.run([sys.executable, "-m", "tatic", "replay", "--score", str(short_run),
                         "--out", str(out)], capture_output=True, text=True)
    assert ok.returncode == 0 and "commit accuracy" in ok.stdout, ok.stdout + ok.stderr
    assert json.loads((out / "rescore.json").read_text())["schema"] == "tatic.rescore/1"
    two = subprocess.run([sys.executable, "-m", "tatic", "replay", str(short_run / "demo.mcap"),
                          str(short_run / "demo.mcap")], capture_output=True, text=True)
    assert two.returncode == 2 and "several only with --score" in two.stderr, two.stderr
