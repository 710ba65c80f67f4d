"""Endpoints beyond loopback: refused by default, allowed only by explicit config and then only
over TLS with the files it needs. These tests check the validation and the Zenoh config that is
built; none of them opens a session to anything but loopback (most open none at all)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tatic.daemon.config import load_config
from tatic.errors import TaticError
from tatic.protocol.net import (
    LOOPBACK_ONLY,
    Security,
    TlsConfig,
    check_endpoint,
    is_loopback,
    session_config,
)

# Documentation addresses (RFC 5737 / RFC 3849) and names: never dialled by these tests.
REMOTE = ["tls/192.0.2.10:7447", "tls/[2001:db8::1]:7447", "tls/robot-cell-3.example:7447",
          "tls/0.0.0.0:7447"]


@pytest.fixture
def pki(tmp_path: Path) -> TlsConfig:
    files = {k: tmp_path / f"{k}.pem" for k in ("ca", "lc", "lk", "cc", "ck")}
    for f in files.values():
        f.write_text("-----BEGIN CERTIFICATE-----\n(test placeholder)\n")
    return TlsConfig(root_ca_certificate=str(files["ca"]), listen_certificate=str(files["lc"]),
                     listen_private_key=str(files["lk"]), connect_certificate=str(files["cc"]),
                     connect_private_key=str(files["ck"]))


@pytest.mark.parametrize("host,loop", [("127.0.0.1", True), ("127.3.2.1", True),
                                       ("[::1]", True), ("localhost", True),
                                       ("10.0.0.1", False), ("0.0.0.0", False),
                                       ("[2001:db8::1]", False), ("localhost.evil", False),
                                       ("127.0.0.1.example", False)])
def test_loopback_is_decided_without_resolving(host: str, loop: bool) -> None:
    assert is_loopback(host) is loop


@pytest.mark.parametrize("ep", ["tcp/127.0.0.1:7447", "tcp/127.0.0.2:1", "tcp/[::1]:7447",
                                "tcp/localhost:65535"])
def test_loopback_tcp_is_the_default(ep: str) -> None:
    assert check_endpoint(ep) == ep


@pytest.mark.parametrize("ep", ["tcp/10.0.0.1:7447", "tcp/0.0.0.0:7447", "tcp/robot:7447",
                                "tcp/[2001:db8::1]:7447", *REMOTE])
def test_anything_else_is_refused_by_default(ep: str) -> None:
    with pytest.raises(TaticError, match="allow_remote|TLS but no"):
        check_endpoint(ep, LOOPBACK_ONLY)


@pytest.mark.parametrize("ep", ["udp/127.0.0.1:7447", "tcp/127.0.0.1", "tcp/127.0.0.1:0",
                                "tcp/127.0.0.1:70000", "tcp/:7447", "127.0.0.1:7447",
                                "tcp/127.0.0.1:7447?iface=eth0", "quic/127.0.0.1:7447", ""])
def test_malformed_endpoints(ep: str) -> None:
    with pytest.raises(TaticError, match="is not tcp/HOST:PORT"):
        check_endpoint(ep)


def test_remote_needs_the_opt_in_tls_and_its_files(pki: TlsConfig) -> None:
    ep = "tls/192.0.2.10:7447"
    with pytest.raises(TaticError, match="allow_remote"):
        check_endpoint(ep, Security(allow_remote=False, tls=pki))
    with pytest.raises(TaticError, match="must be tls/"):
        check_endpoint("tcp/192.0.2.10:7447", Security(allow_remote=True, tls=pki))
    with pytest.raises(TaticError, match="root_ca_certificate"):
        check_endpoint(ep, Security(allow_remote=True))
    no_client = TlsConfig(root_ca_certificate=pki.root_ca_certificate)
    with pytest.raises(TaticError, match="connect_certificate, connect_private_key"):
        check_endpoint(ep, Security(allow_remote=True, tls=no_client))
    with pytest.raises(TaticError, match="listen_certificate"):
        check_endpoint(ep, Security(allow_remote=True, tls=no_client), listen=True)
    for e in REMOTE:
        assert check_endpoint(e, Security(allow_remote=True, tls=pki)) == e
        assert check_endpoint(e, Security(allow_remote=True, tls=pki), listen=True) == e


def test_the_built_zenoh_config_carries_tls_and_acl(pki: TlsConfig, tmp_path: Path) -> None:
    acl = tmp_path / "acl.json5"
    acl.write_text('{enabled: true, default_permission: "deny", rules: [], subjects: [], '
                   "policies: []}")
    sec = Security(allow_remote=True, tls=pki, access_control=str(acl))
    cfg = session_config(["tls/0.0.0.0:7447"], ["tls/192.0.2.10:7447"], sec)  # built, not opened

    def get(key: str):
        return json.loads(cfg.get_json(key))

    assert get("scouting/multicast/enabled") is False and get("mode") == "peer"
    assert get("listen/endpoints") == ["tls/0.0.0.0:7447"]
    assert get("connect/endpoints") == ["tls/192.0.2.10:7447"]
    tls = get("transport/link/tls")
    assert tls["root_ca_certificate"] == str(Path(pki.root_ca_certificate).resolve())
    assert tls["enable_mtls"] is True and tls["verify_name_on_connect"] is True
    assert tls["connect_private_key"] == str(Path(pki.connect_private_key).resolve())
    assert get("access_control")["default_permission"] == "deny"


def test_missing_files_and_a_bad_acl_are_one_clear_error(pki: TlsConfig, tmp_path: Path) -> None:
    gone = TlsConfig(**{**pki.__dict__, "listen_private_key": str(tmp_path / "nope.pem")})
    with pytest.raises(TaticError, match="listen_private_key: file not found"):
        session_config(["tls/127.0.0.1:7447"], (), Security(tls=gone))
    bad = tmp_path / "acl.json5"
    bad.write_text("{enabled: tru")
    with pytest.raises(TaticError, match="not a valid Zenoh access_control"):
        session_config(["tcp/127.0.0.1:7447"], (), Security(access_control=str(bad)))


def test_shipped_daemon_config_stays_on_loopback() -> None:
    n = load_config().network
    assert n.allow_remote is False and not n.tls.configured and not n.access_control
    assert all(is_loopback(e.split("/", 1)[1].rsplit(":", 1)[0]) for e in n.listen + n.connect)


def test_daemon_config_refuses_remote_at_load(pki: TlsConfig, tmp_path: Path) -> None:
    with pytest.raises(TaticError, match="allow_remote"):
        load_config(None, {"network": {"listen": ["tcp/192.0.2.1:7447"]}})
    tls = {k: v for k, v in pki.__dict__.items()}
    cfg = load_config(None, {"network": {"listen": ["tls/0.0.0.0:7447"], "allow_remote": True,
                                         "tls": tls}})
    assert cfg.network.security.allow_remote and cfg.network.tls == pki


def test_shipped_acl_example_is_a_valid_zenoh_section_and_matches_the_docs() -> None:
    import re

    from tatic.daemon.config import default_config_path

    acl = default_config_path().with_name("acl.example.json5")
    cfg = session_config(["tcp/127.0.0.1:7447"], (), Security(access_control=str(acl)))
    got = json.loads(cfg.get_json("access_control"))
    assert got["default_permission"] == "deny" and got["enabled"] is True
    who = {r: p["subjects"] for p in got["policies"] for r in p["rules"]}
    keys = {r["id"]: r["key_exprs"] for r in got["rules"]}
    assert who["state-from-robot"] == ["robot"] and keys["state-from-robot"] == [
        "tatic/arm0/state"]
    assert who["task-from-perception"] == ["perception"]
    assert keys["task-from-perception"] == ["tatic/arm0/task"]
    doc = (Path(__file__).parents[1] / "docs" / "reliability.md").read_text()
    block = re.search(r"```json5\n(.*?)```", doc, re.S).group(1)
    assert block.strip() in acl.read_text()


def test_network_mode() -> None:
    assert load_config(None, {"network": {"mode": "client"}}).network.mode == "client"
    with pytest.raises(TaticError, match="mode must be peer or client"):
        load_config(None, {"network": {"mode": "router"}})
    with pytest.raises(TaticError, match="Zenoh mode"):
        session_config(["tcp/127.0.0.1:7447"], mode="broker")
    router = default_config_path_router()
    import zenoh

    cfg = zenoh.Config.from_json5(router.read_text())
    assert json.loads(cfg.get_json("mode")) == "router"
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert all(is_loopback(e.split("/", 1)[1].rsplit(":", 1)[0])
               for e in json.loads(cfg.get_json("listen/endpoints")))


def default_config_path_router() -> Path:
    from tatic.daemon.config import default_config_path

    return default_config_path().with_name("router.json5")
