"""`tatic daemon` as a real process on loopback Zenoh, fed by a test robot: bad and stale state
is dropped, counted and held on; status, liveliness and the ack protocol work."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import numpy as np
import pytest
from wire_robot import PREFIX, Q0, Robot, wired_daemon

from tatic.protocol import wire
from tatic.protocol.net import endpoint, free_port, open_session
from tatic.sim.robot.scenario import load_scenario


@pytest.fixture(scope="module")
def daemon():
    with wired_daemon() as (robot, _):
        yield robot


def _max_time(text: str, seconds: float) -> str:
    """The scenario with its time limit set (whatever the shipped one is)."""
    out, n = re.subn(r"(?m)^max_time_s = [0-9.]+$", f"max_time_s = {seconds}", text)
    assert n == 1, "the scenario has no max_time_s line"
    return out


def test_valid_state_plans_a_path_and_is_acknowledged(daemon):
    daemon.send(daemon.records(20))
    path = daemon.wait(lambda c: c["kind"] == "path")
    assert path is not None and path["schema"] == wire.COMMAND_SCHEMA
    assert wire.parse_command(json.dumps(path)) is not None
    st = daemon.status()
    assert st["schema"] == wire.STATUS_SCHEMA and st["model_id"] == "rule-baseline/1"
    assert st["counters"]["processed"] >= 20 and st["task"] is True


def test_bad_state_is_dropped_and_counted(daemon):
    before = daemon.status()["counters"]
    daemon.pub.put(b"\x01" * 100)  # not a whole record
    rec = daemon.records(5)
    rec["q"][2, 1] = np.nan
    rec["magic"][3] = 7
    daemon.send(rec)
    dup = daemon.records(1)
    dup["seq"] = daemon.seq - 2  # a sequence number already seen -> duplicate
    old = daemon.records(1)
    old["seq"] = 1  # far behind -> out of order
    daemon.pub.put(wire.encode_state(np.concatenate([dup, old])))
    daemon.send(daemon.records(20))
    c = daemon.status()["counters"]
    assert c["malformed"] - before["malformed"] == 2  # the short message + the bad magic
    assert c["nonfinite"] - before["nonfinite"] == 1
    assert c["duplicate"] - before["duplicate"] == 1
    assert c["out_of_order"] - before["out_of_order"] == 1
    # Only valid, in-order records reached the estimator.
    assert c["processed"] - before["processed"] == 3 + 20


def test_a_gap_in_the_stream_holds_until_data_is_fresh(daemon):
    daemon.send(daemon.records(20))  # a live stream first: the test must not rely on order
    daemon.wait(lambda c: c["kind"] == "path", timeout=5)
    daemon.cmds.clear()
    daemon.t += 0.2  # 200 ms without state (> stale_ms = 50)
    daemon.send(daemon.records(5))
    hold = daemon.wait(lambda c: c["kind"] == "hold", timeout=5)
    assert hold is not None and hold["reason"] == "stale"
    st = daemon.status()
    assert st["hold"] and any("gap" in d for d in st["degraded"])
    daemon.send(daemon.records(20))
    resume = daemon.wait(lambda c: c["kind"] == "resume", timeout=5)
    assert resume is not None
    st = daemon.status()
    assert not st["hold"] and not any("gap" in d for d in st["degraded"])
    assert st["counters"]["gaps"] >= 1


def test_no_state_on_the_wall_clock_holds(daemon):
    # A real-time robot (no lockstep flag) that goes silent: the daemon's timer must hold.
    daemon.cmds.clear()
    daemon.send(daemon.records(3, flags=0), ack=False)
    hold = daemon.wait(lambda c: c["kind"] == "hold", timeout=10)
    assert hold is not None and hold["reason"] == "stale"
    assert any("no valid state" in d for d in daemon.status()["degraded"])


def test_robot_watchdog_holds_when_the_daemon_dies(tmp_path):
    """Real time: the sim holds on its own once the daemon's commands and liveliness stop."""
    from tatic.sim.robot.scenario import default_scenario_path

    text = default_scenario_path().read_text()
    scen = tmp_path / "no_corrections.toml"
    scen.write_text(_max_time(text[:text.index("[[correction]]")], 5.0))
    ep = endpoint(free_port())
    daemon = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--listen", ep,
                               "--engine", "rule"], stdout=subprocess.PIPE, text=True)
    assert "tatic daemon" in daemon.stdout.readline()
    sim = subprocess.Popen([sys.executable, "-m", "tatic", "sim", "--mode", "realtime",
                            "--connect", ep, "--scenario", str(scen), "--out", str(tmp_path),
                            "--quiet"], stdout=subprocess.PIPE, text=True)
    try:
        z = open_session(connect=[ep])

        def processed() -> int:
            for r in z.get(f"{PREFIX}/status", timeout=5.0):
                if r.ok is not None:
                    return json.loads(r.ok.payload.to_bytes())["counters"]["processed"]
            return 0

        deadline = time.monotonic() + 60
        while processed() < 1500:  # the daemon has seen 1.5 s of state: the arm is moving
            assert time.monotonic() < deadline, "the sim never came up"
            time.sleep(0.1)
        z.close()
        daemon.kill()
        assert sim.wait(timeout=60) == 0
    finally:
        for p in (daemon, sim):
            if p.poll() is None:
                p.kill()
    summary = json.loads((tmp_path / "sim.json").read_text())
    assert summary["counts"]["watchdog_holds"] >= 1
    log = np.load(tmp_path / "sim_log.npz")
    cols = [str(c) for c in log["columns"]]
    rows = log["rows"]
    tail = rows[-200:]
    assert np.all(tail[:, cols.index("watchdog")] == 1.0)
    v = np.linalg.norm(tail[:, [cols.index(f"vref_{a}") for a in "xyz"]], axis=1)
    assert v.max() < 1e-3  # standing still on its own
    sigma = rows[:, cols.index("sigma")]
    assert 0.0 < sigma[-1] < 0.99  # stopped mid-segment (not arrived): the watchdog did it


def test_an_abstained_decision_keeps_nominal_behaviour():
    """In-process worker: a push the engine is unsure about is published as `uncertain` and
    changes nothing the robot is told."""
    import tatic_core as tc
    from tatic import models
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon
    from tatic.intent.rules import Output
    from tatic.planner import Task

    d = Daemon(load_config(None, {"service": {"engine": "rule"}}))
    d.task = Task.from_json(load_scenario().task_message())

    class Unsure:
        model_id, spec, decision = "unsure", d.engine.spec, d.engine.decision

        def reset(self):
            pass

        def step(self, fs):
            return Output(probs=np.array([0.3, 0.25, 0.15, 0.15, 0.15]),
                          target_probs=np.array([0.5, 0.5]), direction=np.array([0, 1.0, 0]),
                          magnitude=1.0, speed_scale=0.2, safety_margin=1.0)

    d.engine = Unsure()
    sent, events = [], []
    d.send = lambda body: sent.append(dict(body))
    emit = d.emit
    d.emit = lambda *a, **k: events.append(emit(*a, **k))
    robot = tc.Robot.from_urdf(models.urdf_path("panda"))
    r7 = Robot.__new__(Robot)
    r7.seq, r7.t, r7.tau0 = 0, 0.0, robot.gravity_torque(Q0)
    jac = robot.point_jacobian(Q0, 5, [0.0, 0.0, 0.0])
    push = jac.T @ np.array([0.0, 20.0, 0.0])  # 20 N on link 6
    for k in range(150):  # 3 s: rest, a 0.8 s push, rest
        rec = r7.records(20)
        if 50 <= k < 90:
            rec["tau"] = r7.tau0 - push  # M qdd + h = tau + J^T f at rest
        d._message(0.0, wire.encode_state(rec))
    phases = [e["phase"] for e in events]
    assert "uncertain" in phases and "commit" not in phases
    unc = next(e for e in events if e["phase"] == "uncertain")
    assert unc["acted"] is False and unc["contact"]["link_index"] >= 0
    kinds = {c["kind"] for c in sent}
    assert not kinds & {"hold", "speed"} or all(c.get("scale", 1.0) == 1.0 for c in sent
                                                if c["kind"] == "speed")
    assert sum(c["kind"] == "path" for c in sent) == 1  # the nominal segment only


def test_a_second_sim_on_a_running_daemon_runs_its_own_task(tmp_path):
    """Two `tatic sim` runs one after the other on one daemon (issue 17): the second is a
    restarted robot stream with a task of its own. It used to stop at start with "the daemon
    answered but sent no path": it took the first sim's task in the status for its own, and
    the daemon's old mission waited for a segment the new robot never ran."""
    from tatic.sim.robot.scenario import default_scenario_path

    text = default_scenario_path().read_text()
    short = _max_time(text[:text.index("[[correction]]")], 2.0)
    first, second = tmp_path / "first.toml", tmp_path / "second.toml"
    first.write_text(short)
    old = ('goals = ["fan", "ram_module"]\nhistory = ["side_panel_screw"]\n'
           'current = "side_panel_screw"')
    assert old in short
    second.write_text(short.replace(old, 'goals = ["ram_module", "gpu"]\nhistory = '
                                         '["side_panel_screw", "fan"]\ncurrent = "fan"'))
    ep = endpoint(free_port())
    daemon = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--listen", ep,
                               "--engine", "rule"], stdout=subprocess.PIPE, text=True)
    try:
        assert "tatic daemon" in daemon.stdout.readline()
        paths = []
        for n, scen in enumerate((first, second)):
            out = tmp_path / f"sim{n}"
            r = subprocess.run([sys.executable, "-m", "tatic", "sim", "--connect", ep,
                                "--scenario", str(scen), "--out", str(out), "--quiet"],
                               capture_output=True, text=True, timeout=120)
            assert r.returncode == 0, r.stderr
            cmds = json.loads((out / "sim.json").read_text())["commands"]
            paths.append([c for c in cmds if c["kind"] == "path"])
        z = open_session(connect=[ep])
        try:
            st = next(json.loads(r.ok.payload.to_bytes())
                      for r in z.get(f"{PREFIX}/status", timeout=5.0) if r.ok is not None)
        finally:
            z.close()
    finally:
        daemon.kill()
        daemon.wait(timeout=15)
    # Each sim's first segment goes to a goal of its own task: fan (1), then ram_module (2),
    # which the first task cannot plan (the fan is still in).
    assert paths[0] and paths[0][0]["goal"] == 1 and paths[0][0]["segment"] == 1
    assert paths[1] and paths[1][0]["goal"] == 2 and paths[1][0]["segment"] == 1
    assert st["counters"]["stream_restarts"] == 1
    assert st["task_id"] == wire.task_id(json.dumps(load_scenario(str(second)).task_message()))
