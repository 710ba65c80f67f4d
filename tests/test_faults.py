"""Faults: nothing moves the arm on its own after one.

- In-process worker path (lockstep records): a robot that reports its watchdog hold makes the
  daemon hold as after a Stop; fresh state does not resume it; only the tap gesture does.
- Real processes, `tatic sim --mode realtime`: the daemon is killed (SIGKILL) mid-segment; the
  robot holds within its 200 ms watchdog; a restarted daemon finds the robot held, holds too,
  and the arm stays still until an explicit resume.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from wire_robot import Q0, Robot

from tatic.protocol import wire
from tatic.protocol.net import endpoint, free_port, open_session
from tatic.protocol.wire import FLAG_LOCKSTEP
from tatic.sim.robot.scenario import default_scenario_path, load_scenario

PREFIX = "tatic/arm0"


def _inproc():
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon
    from tatic.planner import Task

    d = Daemon(load_config(None, {"service": {"engine": "rule"}}))
    d.task = Task.from_json(load_scenario().task_message())
    sent: list[dict] = []
    d.send = lambda body: sent.append(dict(body))  # type: ignore[method-assign]
    r = Robot.__new__(Robot)  # its record builder only: no session
    import tatic_core as tc
    from tatic import models

    r.seq, r.t = 0, 0.0
    r._model = tc.Robot.from_urdf(models.urdf_path("panda"))
    r.tau0 = r._model.gravity_torque(Q0)
    return d, sent, r


def test_a_robot_watchdog_hold_ends_only_with_the_tap_gesture() -> None:
    d, sent, r = _inproc()
    wd = FLAG_LOCKSTEP | wire.FLAG_WATCHDOG
    for _ in range(10):
        d._message(0.0, wire.encode_state(r.records(20, flags=wd)))
    holds = [c for c in sent if c["kind"] == "hold"]
    assert len(holds) == 1 and holds[0]["reason"] == "robot watchdog"
    st = d.status()
    assert st["hold"] and any("watchdog" in x for x in st["degraded"])
    # Two seconds of fresh, valid state: still held, no resume of the daemon's own.
    for _ in range(100):
        d._message(0.0, wire.encode_state(r.records(20, flags=wd)))
    assert not any(c["kind"] == "resume" for c in sent) and d.adapter.hold.active
    # The gesture: two short firm taps (80 ms, 25 N) on link 6, 0.25 s apart.
    tap = np.array([0.0, 25.0, 0.0])
    for on in ([True] * 16 + [False] * 50) * 2 + [False] * 40:  # 5 ms per message
        rec = r.push_records(5, tap if on else np.zeros(3), flags=wd)
        d._message(0.0, wire.encode_state(rec))
    resumes = [c for c in sent if c["kind"] == "resume"]
    assert len(resumes) == 1 and resumes[0]["reason"] == "taps", [c["kind"] for c in sent]
    assert resumes[0]["explicit"] is True  # the kind that ends the robot's watchdog latch
    # The robot applies the resume a few ms later: its last flagged records re-hold nothing.
    n = len(sent)
    for _ in range(5):
        d._message(0.0, wire.encode_state(r.records(20, flags=wd)))
    assert not any(c["kind"] == "hold" for c in sent[n:])
    d._message(0.0, wire.encode_state(r.records(20)))
    assert not any("watchdog" in x for x in d.status()["degraded"])


def _scenario(tmp_path: Path, seconds: float) -> Path:
    text = default_scenario_path().read_text()
    head = text[:text.index("[[correction]]")] if "[[correction]]" in text else text
    import re

    head = re.sub(r"max_time_s\s*=\s*[0-9.]+", f"max_time_s = {seconds}", head)
    scen = tmp_path / "no_corrections.toml"
    scen.write_text(head)
    return scen


def _daemon(ep: str, task: Path | None = None) -> subprocess.Popen:
    extra = ["--task", str(task)] if task is not None else []
    p = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--listen", ep, "--engine",
                          "rule", *extra], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True)
    assert "tatic daemon" in p.stdout.readline()
    return p


def test_daemon_killed_then_restarted_the_arm_stays_held(tmp_path: Path) -> None:
    """Realtime mode. Kill -9 mid-segment; restart; the arm must not drive on.

    The restarted daemon is given the task as a file (`--task`, as under systemd), so it
    plans a mission at once and sends its first path while the robot is latched. That path
    must neither move the held arm nor, after the resume, make it jump: it is a new segment
    for the robot, planned from where the hand is."""
    scen = _scenario(tmp_path, 14.0)
    task_file = tmp_path / "task.json"
    task_file.write_text(json.dumps(load_scenario(scen).task_message()))
    ep = endpoint(free_port())
    first = _daemon(ep)
    # This test listens too, and the sim connects to it directly: peers do not forward each
    # other's data, and the robot's own clock at the kill is read from its state stream.
    ep_test = endpoint(free_port())
    z = open_session(listen=[ep_test], connect=[ep])
    sim = subprocess.Popen([sys.executable, "-m", "tatic", "sim", "--mode", "realtime",
                            "--connect", ep, "--connect", ep_test, "--scenario", str(scen),
                            "--out", str(tmp_path), "--quiet"], stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    second = None
    last_stamp = [0.0]

    def on_state(sample) -> None:
        try:
            last_stamp[0] = float(wire.decode_state(sample.payload.to_bytes())["stamp"][-1])
        except wire.DecodeError:
            pass

    sub = z.declare_subscriber(f"{PREFIX}/state", on_state)

    def status() -> dict:
        for r in z.get(f"{PREFIX}/status", timeout=3.0):
            if r.ok is not None:
                return json.loads(r.ok.payload.to_bytes())
        return {}

    try:
        deadline = time.monotonic() + 60
        while status().get("counters", {}).get("processed", 0) < 1500:
            assert time.monotonic() < deadline, "the sim never came up"
            time.sleep(0.1)
        stream_before = status()["stream"]
        first.send_signal(signal.SIGKILL)
        first.wait()
        t_kill = last_stamp[0]  # the robot's clock when the daemon died
        assert t_kill > 1.0, "no state reached this test"
        time.sleep(1.0)
        second = _daemon(ep, task_file)
        deadline = time.monotonic() + 30
        st: dict = {}
        while not any("watchdog" in x for x in st.get("degraded", [])):
            assert time.monotonic() < deadline, f"the restarted daemon never saw the hold: {st}"
            time.sleep(0.2)
            st = status()
        assert st["hold"] is True and st["counters"]["robot_watchdog_holds"] == 1
        assert st["stream"] != stream_before  # subscribers can tell the restart from loss
        t_second = last_stamp[0]
        assert sim.wait(timeout=60) == 0, sim.stdout.read()
    finally:
        sub.undeclare()
        z.close()
        for p in (first, second, sim):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    log = np.load(tmp_path / "sim_log.npz")
    cols = [str(c) for c in log["columns"]]
    rows = log["rows"].astype(np.float64)
    t, wd = rows[:, cols.index("t")], rows[:, cols.index("watchdog")]
    sigma = rows[:, cols.index("sigma")]
    # Held within the 200 ms watchdog of the kill (+ a tick and this test's sampling of the
    # kill). On a loaded machine a late heartbeat may have latched it even earlier: held too.
    t_hold = t[(wd == 1.0) & (t >= t_kill - 0.5)][0]
    print(f"robot clock: daemon killed at {t_kill:.3f} s, watchdog hold at {t_hold:.3f} s "
          f"({1e3 * (t_hold - t_kill):.0f} ms)")
    assert t_hold - t_kill < 0.30, (t_kill, t_hold)
    # Latched through the restart until the explicit resume: the simulated person sees the
    # arm held and gives the tap gesture (its recovery), which the new daemon turns into the
    # one `resume` command.
    summary = json.loads((tmp_path / "sim.json").read_text())
    resumes = [c["t"] for c in summary["commands"]
               if c["kind"] == "resume" and c.get("explicit") and c["t"] > t_hold]
    rec = [r for r in summary["recoveries"] if r.get("resumed_at")]
    assert resumes and rec, (summary["commands"], summary["recoveries"])
    t_res = resumes[0]
    assert t_res >= rec[0]["taps"][0][0]  # after the person's taps began, never before
    held = (t >= t_hold) & (t < t_res - 0.002)  # (log times are float32)
    assert np.all(wd[held] == 1.0)
    v = np.linalg.norm(rows[:, [cols.index(f"vref_{a}") for a in "xyz"]], axis=1)
    still = held & (t >= t_hold + 1.0)  # the speed ramps down within the stop ramp
    assert still.sum() > 1000 and v[still].max() < 1e-3
    seg = rows[:, cols.index("segment")]
    for k in np.unique(seg[still]):  # no progress along any path while held (the new
        assert np.ptp(sigma[still & (seg == k)]) < 1e-6  # daemon's path starts at 0)
    xref = rows[:, [cols.index(f"xref_{a}") for a in "xyz"]]
    # The reference itself stood still, whatever path the new daemon sent meanwhile.
    assert np.ptp(xref[held & (t >= t_hold + 0.2)], axis=0).max() < 1e-4
    assert t_second < t_res  # that stillness covered time with the new daemon up
    # The new daemon's path came while the robot was latched, as a segment the robot had
    # not run (its own numbering continues the robot's, never restarts at 1).
    seg_at_kill = int(seg[t <= t_kill][-1])
    new_paths = [c for c in summary["commands"] if c["kind"] == "path" and c["t"] > t_hold]
    assert new_paths and new_paths[0]["t"] < t_res, summary["commands"]
    assert all(c["segment"] > seg_at_kill for c in new_paths), (seg_at_kill, new_paths)
    # Recovery: after the resume the arm goes on, from where it stood, without a jump (a
    # path's own speed ramps up from rest; the IK's cap is 1 m/s). (Later, on a loaded
    # machine, a heartbeat late by 200 ms may latch the watchdog again: the person taps again.)
    after = (t > t_res) & (t < t_res + 0.3)
    assert np.all(wd[(t > t_res + 0.01) & (t < t_res + 0.1)] == 0.0)
    assert v[after].max() < 0.3, v[after].max()
    moved = np.linalg.norm(xref[-1] - xref[still][-1])
    assert moved > 1e-2 or sigma[-1] > sigma[still][-1] + 1e-3, moved


def test_sim_killed_the_daemon_holds_then_adopts_the_restarted_robot(tmp_path: Path) -> None:
    """Realtime mode. Kill -9 the robot process mid-segment: the daemon sends `hold` within
    its stale_ms (50 ms, wall clock); a restarted robot (seq and clock from 0) is adopted as a
    new stream without restarting the daemon."""
    scen = _scenario(tmp_path, 6.0)
    ep = endpoint(free_port())
    daemon = _daemon(ep)
    z = open_session(connect=[ep])
    holds: list[tuple[float, dict]] = []

    def on_cmd(sample) -> None:
        msg = wire.parse_command(sample.payload.to_bytes())
        if msg is not None and msg["kind"] == "hold":
            holds.append((time.monotonic(), msg))

    sub = z.declare_subscriber(f"{PREFIX}/command", on_cmd)

    def status() -> dict:
        for r in z.get(f"{PREFIX}/status", timeout=3.0):
            if r.ok is not None:
                return json.loads(r.ok.payload.to_bytes())
        return {}

    def sim(out: Path) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "tatic", "sim", "--mode", "realtime",
                                 "--connect", ep, "--scenario", str(scen), "--out", str(out),
                                 "--quiet"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)

    first = sim(tmp_path / "a")
    second = None
    try:
        deadline = time.monotonic() + 60
        while status().get("counters", {}).get("processed", 0) < 1500:
            assert time.monotonic() < deadline, "the sim never came up"
            time.sleep(0.1)
        holds.clear()
        first.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        first.wait()
        deadline = time.monotonic() + 5
        while not holds:
            assert time.monotonic() < deadline, "the daemon never held"
            time.sleep(0.005)
        t_hold, msg = holds[0]
        print(f"wall clock: sim killed, daemon hold {1e3 * (t_hold - t_kill):.0f} ms later")
        assert msg["reason"] == "stale" and t_hold - t_kill < 0.5
        st = status()
        assert st["hold"] is True and any("no valid state" in x for x in st["degraded"])
        processed = st["counters"]["processed"]
        second = sim(tmp_path / "b")
        deadline = time.monotonic() + 60
        while st["counters"]["processed"] < processed + 1000:
            assert time.monotonic() < deadline, f"the restarted robot was never adopted: {st}"
            time.sleep(0.2)
            st = status()
        assert st["counters"]["stream_restarts"] == 1 and daemon.poll() is None
        assert not any("no valid state" in x for x in st["degraded"])
        assert second.wait(timeout=60) == 0
    finally:
        sub.undeclare()
        z.close()
        for p in (first, second, daemon):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
