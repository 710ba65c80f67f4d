"""Mutual TLS and access control on loopback, with certificates made in the test (tests/pki.py):
a real `tatic daemon` listening on tls/localhost with the shipped ACL example. A client without
a certificate, with one from another CA, or on plain tcp gets nothing. Only the robot's state
and the perception's task are taken in; a viewer is read-only. On the robot side, commands are
taken from the daemon only (the shipped robot ACL example)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from wire_robot import PREFIX, Robot

from tatic.daemon.config import default_config_path
from tatic.protocol.net import Security, TlsConfig, free_port, open_session
from tatic.sim.robot.scenario import load_scenario

pytest.importorskip("cryptography")
from pki import Pki  # noqa: E402

ACL = default_config_path().with_name("acl.example.json5")
ROBOT_ACL = default_config_path().with_name("acl.robot.example.json5")


def _client(pki: Pki, cn: str | None, ca: Path | None = None) -> Security:
    if cn is None:  # trusts the server, presents no certificate
        return Security(tls=TlsConfig(str(ca or pki.ca), enable_mtls=False))
    crt, key = pki.issue(cn)
    return Security(tls=TlsConfig(str(ca or pki.ca), connect_certificate=str(crt),
                                  connect_private_key=str(key)))


def _status(z) -> dict | None:
    for r in z.get(f"{PREFIX}/status", timeout=2.0):
        if r.ok is not None:
            return json.loads(r.ok.payload.to_bytes())
    return None


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pki")
    pki = Pki(tmp / "cell")
    crt, key = pki.issue("daemon")
    port = free_port()
    ep = f"tls/localhost:{port}"
    cfg = tmp / "daemon.toml"
    cfg.write_text(f'''[network]
listen = ["{ep}"]
access_control = "{ACL}"
[network.tls]
root_ca_certificate = "{pki.ca}"
listen_certificate = "{crt}"
listen_private_key = "{key}"
connect_certificate = "{crt}"
connect_private_key = "{key}"
''')
    proc = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--config", str(cfg),
                             "--engine", "rule"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        first = proc.stdout.readline()
        assert "tatic daemon" in first and "error" not in first, first
        yield pki, ep, tmp
    finally:
        proc.terminate()
        proc.wait(timeout=15)


def test_only_clients_with_a_cell_certificate_get_in(cell) -> None:
    pki, ep, tmp = cell
    port = ep.rsplit(":", 1)[1]
    stranger = Pki(tmp / "stranger", "another CA")
    cases = {"cell certificate": (_client(pki, "viewer"), ep),
             "no certificate": (_client(pki, None), ep),
             "another CA's certificate": (_client(stranger, "viewer", ca=pki.ca), ep),
             "plain tcp": (Security(), f"tcp/127.0.0.1:{port}")}
    got = {}
    for name, (sec, e) in cases.items():
        z = open_session(connect=[e], security=sec)
        try:
            deadline = time.monotonic() + (10 if name == "cell certificate" else 3)
            st = None
            while st is None and time.monotonic() < deadline:
                st = _status(z)
            got[name] = st is not None
        finally:
            z.close()
    assert got == {"cell certificate": True, "no certificate": False,
                   "another CA's certificate": False, "plain tcp": False}


def test_only_the_robot_state_and_the_perception_task_are_taken_in(cell) -> None:
    pki, ep, _ = cell
    robot = Robot(ep, _client(pki, "robot"))
    viewer = Robot(ep, _client(pki, "viewer"))
    perception = open_session(connect=[ep], security=_client(pki, "perception"))
    try:
        deadline = time.monotonic() + 10
        while _status(viewer.z) is None:
            assert time.monotonic() < deadline
        base = _status(viewer.z)
        task = json.dumps(load_scenario().task_message())
        # The viewer tries to drive the daemon: state, a task, and garbage tasks.
        viewer.pub.put(b"\x00" * 320)
        viewer.z.put(f"{PREFIX}/task", task)
        viewer.z.put(f"{PREFIX}/task", b"\xff not a task")
        time.sleep(1.0)
        st = _status(viewer.z)
        assert st["counters"]["received"] == base["counters"]["received"]
        assert st["counters"]["malformed"] == base["counters"]["malformed"]
        assert st["task"] is False and st["drops"].get("task", 0) == 0
        # The perception's task and the robot's state are taken in; commands reach the robot.
        perception.put(f"{PREFIX}/task", task)
        deadline = time.monotonic() + 10
        while not _status(viewer.z)["task"]:
            assert time.monotonic() < deadline, "the perception's task was refused"
            time.sleep(0.1)
        robot.send(robot.records(20))  # acknowledged: state in, heartbeat out
        assert robot.wait(lambda c: c["kind"] == "path", timeout=10) is not None
        # A read-only viewer sees the daemon's commands too.
        assert viewer.wait(lambda c: c["kind"] == "heartbeat", timeout=5) is not None
        assert _status(viewer.z)["counters"]["received"] == 20
    finally:
        for z in (robot.z, viewer.z, perception):
            z.close()


def test_robot_side_takes_commands_from_the_daemon_only(tmp_path: Path) -> None:
    """The robot driver listens with the robot ACL; the daemon's and a viewer's sessions
    connect to it; only the daemon's commands arrive."""
    pki = Pki(tmp_path / "cell")
    rc, rk = pki.issue("robot")
    ep = f"tls/localhost:{free_port()}"
    robot = open_session(listen=[ep], security=Security(
        tls=TlsConfig(str(pki.ca), str(rc), str(rk), str(rc), str(rk)),
        access_control=str(ROBOT_ACL)))
    got: list[bytes] = []
    robot.declare_subscriber(f"{PREFIX}/command", lambda s: got.append(s.payload.to_bytes()))
    others = {cn: open_session(connect=[ep], security=_client(pki, cn))
              for cn in ("daemon", "viewer")}
    try:
        time.sleep(1.0)
        for cn, z in others.items():
            z.put(f"{PREFIX}/command", f"from {cn}".encode())
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        assert got == [b"from daemon"]
    finally:
        for z in (*others.values(), robot):
            z.close()
