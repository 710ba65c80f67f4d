"""Access control on the cell's router (`python -m tatic.daemon.router`), on loopback only.

- With an ACL that denies one key, a put on it through the router is not delivered, while a
  put on an allowed key is (plain tcp on 127.0.0.1; subjects by interface).
- The shipped router ACL over mutual TLS, certificates made in the test (tests/pki.py): a
  viewer's command or state never reaches the robot or the daemon, the daemon's command and
  the robot's state do.
- A router configured beyond loopback without an ACL, or with one that does not deny by
  default, refuses to start (exit 2, one line). Nothing is dialled: the check comes first.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tatic.daemon.config import default_config_path
from tatic.protocol.net import Security, TlsConfig, endpoint, free_port, open_session

ROUTER_ACL = default_config_path().with_name("acl.router.example.json5")
P = "tatic/arm0"

DENY_COMMAND = """{
  enabled: true,
  default_permission: "allow",
  rules: [ { id: "no-command", permission: "deny", flows: ["ingress", "egress"],
             messages: ["put"], key_exprs: ["tatic/arm0/command"] } ],
  subjects: [ { id: "local", interfaces: ["lo"] } ],
  policies: [ { rules: ["no-command"], subjects: ["local"] } ],
}"""


def _router(*args: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "tatic.daemon.router", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()
    assert first.startswith("tatic router: listening"), first + proc.stderr.read()
    return proc


class Inbox:
    """A client's subscriptions: what arrived on each key."""

    def __init__(self, z, keys: list[str]) -> None:
        self.got: dict[str, list[bytes]] = {k: [] for k in keys}
        self.lock = threading.Lock()
        self.subs = [z.declare_subscriber(k, self._cb(k)) for k in keys]

    def _cb(self, key: str):
        def on(sample) -> None:
            with self.lock:
                self.got[key].append(sample.payload.to_bytes())
        return on

    def wait(self, key: str, payload: bytes, timeout: float = 5.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if payload in self.got[key]:
                    return True
            time.sleep(0.02)
        return False


def _put_until(z, key: str, payload: bytes, inbox: Inbox, probe_key: str,
               probe: bytes) -> None:
    """Put `payload`, and a probe on an allowed key after it: once the probe arrived, the
    payload had every chance to arrive as well (same session, same route, in order)."""
    for _ in range(3):
        z.put(key, payload)
        z.put(probe_key, probe)
        if inbox.wait(probe_key, probe, 2.0):
            return
    raise AssertionError(f"the allowed probe on {probe_key} never arrived")


def test_a_denied_key_is_not_delivered_through_the_router(tmp_path: Path) -> None:
    acl = tmp_path / "deny_command.json5"
    acl.write_text(DENY_COMMAND)
    ep = endpoint(free_port())
    router = _router("--listen", ep, "--access-control", str(acl))
    sub = pub = None
    try:
        sub = open_session(connect=[ep], mode="client")
        pub = open_session(connect=[ep], mode="client")
        inbox = Inbox(sub, [f"{P}/command", f"{P}/state"])
        time.sleep(0.3)  # the subscriptions reach the router
        _put_until(pub, f"{P}/command", b"rogue command", inbox, f"{P}/state", b"state")
        time.sleep(0.3)
        assert inbox.got[f"{P}/command"] == [], inbox.got[f"{P}/command"]
        assert router.poll() is None
    finally:
        for z in (sub, pub):
            if z is not None:
                z.close()
        router.terminate()
        router.wait(10)


def test_the_shipped_router_acl_over_mutual_tls(tmp_path: Path) -> None:
    pytest.importorskip("cryptography")
    sys.path.insert(0, str(Path(__file__).parent))
    from pki import Pki

    pki = Pki(tmp_path / "cell")
    crt, key = pki.issue("router")
    ep = f"tls/localhost:{free_port()}"
    cfg = tmp_path / "router.toml"
    cfg.write_text(f'''[network]
listen = ["{ep}"]
access_control = "{ROUTER_ACL}"
[network.tls]
root_ca_certificate = "{pki.ca}"
listen_certificate = "{crt}"
listen_private_key = "{key}"
''')
    router = _router("--config", str(cfg))
    sessions = []

    def client(cn: str):
        c, k = pki.issue(cn)
        z = open_session(connect=[ep], mode="client", security=Security(tls=TlsConfig(
            str(pki.ca), connect_certificate=str(c), connect_private_key=str(k))))
        sessions.append(z)
        return z

    try:
        robot, daemon, viewer = client("robot"), client("daemon"), client("viewer")
        at_robot = Inbox(robot, [f"{P}/command"])
        at_daemon = Inbox(daemon, [f"{P}/state", f"{P}/task"])
        at_viewer = Inbox(viewer, [f"{P}/state", f"{P}/command"])
        time.sleep(0.5)
        # The daemon's command reaches the robot; the viewer's, put before it, does not.
        _put_until(daemon, f"{P}/command", b"warm-up", at_robot, f"{P}/command", b"warm-up")
        viewer.put(f"{P}/command", b"viewer command")
        daemon.put(f"{P}/command", b"daemon command")
        assert at_robot.wait(f"{P}/command", b"daemon command")
        assert at_viewer.wait(f"{P}/command", b"daemon command")  # read-only, but it reads
        # The robot's state reaches the daemon; the viewer's state and task do not.
        viewer.put(f"{P}/state", b"viewer state")
        viewer.put(f"{P}/task", b"viewer task")
        robot.put(f"{P}/state", b"robot state")
        assert at_daemon.wait(f"{P}/state", b"robot state")
        time.sleep(0.3)
        assert b"viewer command" not in at_robot.got[f"{P}/command"]
        assert at_daemon.got[f"{P}/state"] == [b"robot state"]
        assert at_daemon.got[f"{P}/task"] == []
        # Only the daemon commands: the robot's own put on command reaches no one through
        # the router (its own session delivers it locally, which no router can stop).
        robot.put(f"{P}/command", b"robot command")
        daemon.put(f"{P}/command", b"daemon command 2")
        assert at_viewer.wait(f"{P}/command", b"daemon command 2")
        time.sleep(0.2)
        assert b"robot command" not in at_viewer.got[f"{P}/command"]
    finally:
        for z in sessions:
            z.close()
        router.terminate()
        router.wait(10)


def _refused(*args: str) -> str:
    out = subprocess.run([sys.executable, "-m", "tatic.daemon.router", *args],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out
    assert out.stdout == "" and len(out.stderr.strip().splitlines()) == 1, out.stderr
    return out.stderr


def test_a_router_beyond_loopback_needs_a_default_deny_acl(tmp_path: Path) -> None:
    pytest.importorskip("cryptography")
    sys.path.insert(0, str(Path(__file__).parent))
    from pki import Pki

    pki = Pki(tmp_path / "cell")
    crt, key = pki.issue("router")
    tls = (f'[network.tls]\nroot_ca_certificate = "{pki.ca}"\n'
           f'listen_certificate = "{crt}"\nlisten_private_key = "{key}"\n')
    remote = '[network]\nlisten = ["tls/192.0.2.10:7447"]\nallow_remote = true\n'  # RFC 5737
    no_acl = tmp_path / "no_acl.toml"
    no_acl.write_text(remote + tls)
    assert "no access control" in _refused("--config", str(no_acl))
    allow = tmp_path / "allow.json5"
    allow.write_text(DENY_COMMAND)  # default_permission: "allow"
    lax = tmp_path / "lax.toml"
    lax.write_text(remote.replace("allow_remote", f'access_control = "{allow}"\nallow_remote')
                   + tls)
    assert "default_permission" in _refused("--config", str(lax))
    # And plain tcp beyond loopback stays refused whatever the ACL (net.check_endpoint).
    tcp = tmp_path / "tcp.toml"
    tcp.write_text(f'[network]\nlisten = ["tcp/192.0.2.10:7447"]\nallow_remote = true\n'
                   f'access_control = "{ROUTER_ACL}"\n')
    assert "tls/" in _refused("--config", str(tcp))
