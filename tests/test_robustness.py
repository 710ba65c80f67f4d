"""Any bytes on any key never stop `tatic daemon`: after garbage on state, task, status queries
and the keys it only writes, the same process still acknowledges state, still decides on a
real push, still answers its status and still holds the robot when state stops. Real
processes, real Zenoh sessions on loopback (lockstep flag unless said otherwise)."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
import zenoh
from wire_robot import PREFIX, Robot, start_daemon, wired_daemon

from tatic.protocol import wire
from tatic.protocol.net import endpoint, free_port
from tatic.sim.robot.scenario import load_scenario

RNG = np.random.default_rng(15)
# Bytes no parser expects: empty, not UTF-8, not JSON, JSON of the wrong shape, deep nesting,
# huge numbers, and large random blobs (4 MB is over every size limit).
GARBAGE: list[bytes] = [
    b"", b"\x00", b"\xff\xfe\xfd", b"\x80" * 321, b"{", b"[]", b"null", b"1e999", b'"x"',
    b"[" * 50_000 + b"]" * 50_000, b'{"schema": "tatic.task/1"}',
    b'{"schema": "tatic.command/1", "kind": "hold", "seq": 1, "stamp": 0}',
    RNG.bytes(1000), RNG.bytes(wire.STATE_SIZE), RNG.bytes(4 << 20),
]


def _task(**change) -> bytes:
    msg = load_scenario().task_message()
    msg.update(change)
    return json.dumps(msg).encode()


# Task messages that are JSON objects of the right schema with wrong contents.
BAD_TASKS = [
    _task(components=[{"position": [0, 0, "x"]}, {"position": [1, 1, 1]}]),
    _task(components=[{"position": [0, 0, 0], "yaw": "north"}] * 3),
    _task(components=[[0, 0, 0], [1, 1, 1]]),
    _task(goals=[0, 0]), _task(goals=[True, False]), _task(goals="01"),
    _task(hw={"centre": [0, 0, 0], "radius": -1}), _task(hw=[1, 2, 3]),
    _task(hw={"centre": [0, 0, float("nan")], "radius": 0.3}),
    _task(history=[99]), _task(history={"a": 1}), _task(current="now"),
    _task(relations={"connected": [[0, 99]]}), _task(relations={"connected": "all"}),
    _task(relations=[1]),
]


def _status(robot: Robot, selector: str = f"{PREFIX}/status", **kw) -> dict | None:
    for r in robot.z.get(selector, timeout=5.0, **kw):
        if r.ok is not None:
            return json.loads(r.ok.payload.to_bytes())
    return None


@pytest.fixture(scope="module")
def live():
    with wired_daemon(_task()) as (robot, proc):
        robot.send(robot.records(20))
        assert robot.wait(lambda c: c["kind"] == "path") is not None
        yield robot, proc


def _push_and_commit(robot: Robot) -> dict:
    """A 0.8 s, 20 N lateral push on link 6 between rests: the rule engine commits on it."""
    n0 = len(robot.events)
    for k in range(80):
        push = 10 <= k < 50
        robot.send(robot.push_records(20, np.array([0.0, 20.0, 0.0]) if push else np.zeros(3)))
    ev = robot.wait_event(lambda e: e["phase"] == "commit" and robot.events.index(e) >= n0,
                          timeout=10)
    assert ev is not None, [e["phase"] for e in robot.events[n0:]]
    return ev


def test_garbage_on_every_key_leaves_the_daemon_processing(live):
    robot, proc = live
    before = _status(robot)
    assert before is not None and before["health"] in ("ok", "degraded")
    # Blocking puts: under load a dropping put may lose a message of the burst on the way
    # (seen once in CI: 28 of 30 task messages arrived); this test is of the daemon, not of
    # the transport.
    block = zenoh.CongestionControl.BLOCK
    for g in GARBAGE:
        for key in ("state", "task", "command", "intent", "contact", "status", "alive/daemon"):
            robot.z.put(f"{PREFIX}/{key}", g, congestion_control=block)
    for t in BAD_TASKS:
        robot.z.put(f"{PREFIX}/task", t, congestion_control=block)
        # The worker reads the latest task message between state messages: let it see each.
        robot.send(robot.records(1))
    # Status queries carrying garbage (a payload, odd parameters) are still answered.
    for g in GARBAGE[:12]:
        assert _status(robot, payload=g) is not None
    for params in ("x", "a=b;c=d", "_time=[..]", "%ff%fe", "a=" + "z" * 2000):
        assert _status(robot, f"{PREFIX}/status?{params}") is not None
    # The same worker still processes state: each message is acknowledged.
    robot.send(robot.records(20))
    st = _status(robot)
    assert proc.poll() is None and st["health"] != "failed"
    assert st["drops"].get("task", 0) - before["drops"].get("task", 0) >= \
        len(GARBAGE) + len(BAD_TASKS) - 1  # the 4 MB blob is dropped before parsing too
    assert st["drops"].get("state", 0) - before["drops"].get("state", 0) >= len(GARBAGE) - 1
    assert st["counters"]["malformed"] > before["counters"]["malformed"]
    assert any("bad task" in d for d in st["degraded"])
    # A good task message clears the task complaint (the running mission keeps its task).
    robot.z.put(f"{PREFIX}/task", _task())
    robot.send(robot.records(20))
    assert not any("bad task" in d for d in _status(robot)["degraded"])


def test_after_garbage_a_real_push_is_decided(live):
    robot, proc = live
    for g in GARBAGE:
        robot.z.put(f"{PREFIX}/state", g)
        robot.z.put(f"{PREFIX}/task", g)
    ev = _push_and_commit(robot)
    assert ev["contact"]["link_index"] >= 0 and ev["schema"] == wire.INTENT_SCHEMA
    assert ev["stream"] == _status(robot)["stream"]  # the additive restart marker
    assert proc.poll() is None


def test_after_garbage_state_that_stops_still_holds(live):
    """Real-time records (no lockstep flag), then only garbage: the daemon's timer holds."""
    robot, proc = live
    robot.cmds.clear()
    robot.send(robot.records(3, flags=0), ack=False)
    for g in GARBAGE[:12]:
        robot.z.put(f"{PREFIX}/state", g)
    hold = robot.wait(lambda c: c["kind"] == "hold", timeout=10)
    assert hold is not None and hold["reason"] == "stale"
    # and it comes back: fresh state lifts the stale hold
    robot.send(robot.records(40))
    assert robot.wait(lambda c: c["kind"] == "resume", timeout=10) is not None
    assert proc.poll() is None


def test_drop_log_is_rate_limited_per_kind():
    import io

    from tatic.daemon.guard import DropLog

    out = io.StringIO()
    log = DropLog("t", interval_s=60.0, stream=out)
    for _ in range(1000):
        log.drop("state", "bad")
        log.drop("task", "bad")
    assert log.counts() == {"state": 1000, "task": 1000}
    assert log.lines == 2 and out.getvalue().count("\n") == 2  # one line per kind
    log.interval_s = 0.0
    log.drop("state", "again")
    assert "+999 more" in out.getvalue().splitlines()[-1]


def test_a_late_subscriber_fetches_the_recent_events(live):
    """The intent publisher keeps a history (intent_history): a subscriber that starts after
    the commit (late, or restarted) still gets it, with the same stream id."""
    import zenoh.ext as zext

    from tatic.protocol.net import open_session

    robot, _ = live
    ev = _push_and_commit(robot)
    late = open_session(connect=[robot.ep])
    got: list[dict] = []
    try:
        sub = zext.declare_advanced_subscriber(
            late, f"{PREFIX}/intent", lambda s: got.append(json.loads(s.payload.to_bytes())),
            history=zext.HistoryConfig(detect_late_publishers=True, max_samples=100))
        deadline = time.monotonic() + 10
        while not any(e.get("seq") == ev["seq"] for e in got):
            assert time.monotonic() < deadline, f"no history: {[e.get('seq') for e in got]}"
            time.sleep(0.05)
        old = next(e for e in got if e.get("seq") == ev["seq"])
        assert old == ev and old["stream"] == ev["stream"]
        sub.undeclare()
    finally:
        late.close()


def _bad_commands() -> list[bytes]:
    """Commands that look almost right: each must be rejected by the robot, none obeyed."""
    base = {"schema": wire.COMMAND_SCHEMA, "robot": "arm0", "seq": 10**6, "stamp": 0.0}
    bad = [{**base, "kind": "speed", "scale": s} for s in (2.0, -1.0, None, "0.5", True)]
    bad += [{**base, "kind": "heartbeat", "ack": a} for a in ("x", 1.5, None, [1])]
    bad += [{**base, "kind": "hold", "reason": 3}, {**base, "kind": "resume", "explicit": "yes"},
            {**base, "kind": "path", "segment": 0, "goal": 1, "sigma": [0, 1], "t": [0, 1],
             "p": [[0, 0, 0], [1e9, 0, 0]], "quat": [1, 0, 0, 0], "keep_out": []},
            {**base, "kind": "path", "segment": 0, "goal": 1, "sigma": [[0, 1]], "t": [0, 1],
             "p": [[0, 0, 0], [1, 0, 0]], "quat": [0, 0, 0, 0], "keep_out": []},
            {**base, "kind": "stop"}, {**base, "seq": -1, "kind": "hold"}]
    return [json.dumps(b).encode() for b in bad]


def test_sim_robot_side_survives_garbage_commands(tmp_path) -> None:
    """`tatic sim` (lockstep) with garbage and near-miss commands on its command key before
    and while it runs: all rejected and counted, none obeyed, and the run goes on."""
    import subprocess
    import sys

    from tatic.protocol.net import open_session
    from tatic.sim.robot.scenario import default_scenario_path

    text = default_scenario_path().read_text()
    head = text[:text.index("[[correction]]")] if "[[correction]]" in text else text
    import re

    scen = tmp_path / "short.toml"
    scen.write_text(re.sub(r"max_time_s\s*=\s*[0-9.]+", "max_time_s = 4.0", head))
    ep = endpoint(free_port())
    ep_bad = endpoint(free_port())
    daemon = start_daemon(ep)
    bad_z = open_session(listen=[ep_bad])  # the sim connects to it too: peers do not forward
    sim = subprocess.Popen([sys.executable, "-m", "tatic", "sim", "--connect", ep, "--connect",
                            ep_bad, "--scenario", str(scen), "--out", str(tmp_path), "--quiet"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sent = 0
    try:
        junk = GARBAGE[:12] + _bad_commands()
        deadline = time.monotonic() + 120
        while sim.poll() is None and time.monotonic() < deadline:
            for g in junk:
                bad_z.put(f"{PREFIX}/command", g)
                sent += 1
            time.sleep(0.05)
        out = sim.communicate(timeout=30)[0]
        assert sim.returncode == 0, out
    finally:
        bad_z.close()
        if sim.poll() is None:
            sim.kill()
        daemon.terminate()
        daemon.wait(timeout=15)
    summary = json.loads((tmp_path / "sim.json").read_text())
    assert summary["counts"]["rejected"] >= len(junk)  # at least the first round reached it
    assert all(c["seq"] != 10**6 for c in summary["commands"])  # no near-miss was obeyed
    log = np.load(tmp_path / "sim_log.npz")
    cols = [str(c) for c in log["columns"]]
    sigma = log["rows"][:, cols.index("sigma")]
    assert sigma.max() > 0.3  # it kept following the daemon's path
    # Logged, rate-limited: one line per kind per 10 s, not one per bad message.
    lines = [ln for ln in out.splitlines() if "tatic sim: dropped a bad command" in ln]
    assert 1 <= len(lines) <= 2 and sent > 100, (len(lines), sent)
