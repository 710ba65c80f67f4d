"""Zenoh sessions: loopback by default; other endpoints only by explicit config, and then TLS.

Multicast scouting is always off and every endpoint is named. An endpoint is `tcp/HOST:PORT`
or `tls/HOST:PORT`. Loopback hosts (127.0.0.0/8, ::1, localhost) are always accepted. Any
other host (another machine, or 0.0.0.0 = every interface) is refused unless the network
config says `allow_remote = true`, the endpoint is `tls/`, and the TLS files it needs are
configured: a root CA always, a certificate and key for listening, and with mutual TLS a
certificate and key for connecting too. An optional Zenoh access-control file restricts who
may publish what (docs/reliability.md ships an example). Every shipped config and test stays
on loopback: nothing here ever connects anywhere by itself.
"""

from __future__ import annotations

import ipaddress
import json
import socket
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tatic.errors import TaticError

PROTOCOLS = ("tcp", "tls")
# peer: point to point (the default: one daemon, one robot); client: through a router (a cell
# of several arms, tatic.daemon.router); router: the router itself.
MODES = ("peer", "client", "router")


@dataclass(frozen=True)
class TlsConfig:
    """Zenoh's `transport/link/tls` keys (zenoh.io/docs/manual/tls), as file paths."""

    root_ca_certificate: str = ""  # the CA that signed the peers' certificates
    listen_certificate: str = ""  # this process's certificate when it listens
    listen_private_key: str = ""
    connect_certificate: str = ""  # this process's certificate when it connects (mTLS)
    connect_private_key: str = ""
    enable_mtls: bool = True  # both sides present certificates: an unknown client is refused
    verify_name_on_connect: bool = True  # the server certificate must name the host dialled

    @property
    def configured(self) -> bool:
        return bool(self.root_ca_certificate)


@dataclass(frozen=True)
class Security:
    """What a session may reach beyond loopback, and how it is protected."""

    allow_remote: bool = False  # explicit opt-in to endpoints off this machine (tls/ only)
    tls: TlsConfig = field(default_factory=TlsConfig)
    access_control: str = ""  # a JSON5 file: the value of Zenoh's `access_control` section


LOOPBACK_ONLY = Security()


def _split(ep: str) -> tuple[str, str, int]:
    proto, sep, rest = ep.partition("/")
    host, colon, port = rest.rpartition(":")
    if not sep or not colon or proto not in PROTOCOLS or not host or not port.isdigit() \
            or not 0 < int(port) < 65536 or "?" in rest or "#" in rest:
        raise TaticError(f"endpoint {ep!r} is not tcp/HOST:PORT or tls/HOST:PORT")
    return proto, host, int(port)


def is_loopback(host: str) -> bool:
    """127.0.0.0/8, ::1 or `localhost`; no name is ever resolved (that would be traffic)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False  # a host name: another machine as far as tatic can tell


def check_endpoint(ep: str, security: Security = LOOPBACK_ONLY, *, listen: bool = False) -> str:
    """The endpoint, if this security config allows it; else one clear TaticError."""
    proto, host, _ = _split(ep)
    tls = security.tls
    if proto == "tls" and not tls.configured:
        raise TaticError(f"endpoint {ep!r} is TLS but no [network.tls] root_ca_certificate "
                         "is configured")
    if is_loopback(host):
        pass
    elif not security.allow_remote:
        raise TaticError(f"endpoint {ep!r} is not on this machine: tatic stays on loopback "
                         "(tcp/127.0.0.1:PORT) unless the network config sets allow_remote = "
                         "true with TLS (docs/reliability.md)")
    elif proto != "tls":
        raise TaticError(f"endpoint {ep!r}: an endpoint off this machine must be tls/HOST:PORT "
                         "(unencrypted tcp is for loopback only)")
    if proto == "tls":
        need = (["listen_certificate", "listen_private_key"] if listen else
                ["connect_certificate", "connect_private_key"] if tls.enable_mtls else [])
        missing = [k for k in need if not getattr(tls, k)]
        if missing:
            raise TaticError(f"endpoint {ep!r} needs [network.tls] {', '.join(missing)}")
    return ep


def _check_files(security: Security) -> None:
    t = security.tls
    for key in ("root_ca_certificate", "listen_certificate", "listen_private_key",
                "connect_certificate", "connect_private_key"):
        path = getattr(t, key)
        if path and not Path(path).is_file():
            raise TaticError(f"[network.tls] {key}: file not found: {path}")
    if security.access_control and not Path(security.access_control).is_file():
        raise TaticError(f"[network] access_control: file not found: {security.access_control}")


def session_config(listen: Sequence[str] = (), connect: Sequence[str] = (),
                   security: Security = LOOPBACK_ONLY, *, timestamping: bool = False,
                   mode: str = "peer"):
    import zenoh

    listen = [check_endpoint(e, security, listen=True) for e in listen]
    connect = [check_endpoint(e, security) for e in connect]
    _check_files(security)
    cfg = zenoh.Config()
    if mode not in MODES:
        raise TaticError(f"Zenoh mode {mode!r}: one of {', '.join(MODES)}")
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    # Zenoh's shared memory (on by default since 1.x) carries every message over 3 KB, a
    # state block among them, through a 16 MB pool per process; a peer maps each sender's
    # pool and keeps it for its own lifetime (eclipse-zenoh/zenoh#2787), and the pools' files
    # outlive their processes in /dev/shm. A daemon that meets a restarted robot process grew
    # 16-20 MB per restart (docs/reliability.md, "Soak"). Messages here are kilobytes at
    # 50 Hz: loopback TCP costs nothing measurable, so SHM is off for every tatic session.
    cfg.insert_json5("transport/shared_memory/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    cfg.insert_json5("connect/endpoints", json.dumps(connect))
    if timestamping:  # Zenoh's advanced publisher (a history for late subscribers) needs it
        cfg.insert_json5("timestamping/enabled", "true")
    t = security.tls
    if t.configured:
        for key in ("root_ca_certificate", "listen_certificate", "listen_private_key",
                    "connect_certificate", "connect_private_key"):
            if getattr(t, key):
                cfg.insert_json5(f"transport/link/tls/{key}",
                                 json.dumps(str(Path(getattr(t, key)).resolve())))
        cfg.insert_json5("transport/link/tls/enable_mtls", json.dumps(t.enable_mtls))
        cfg.insert_json5("transport/link/tls/verify_name_on_connect",
                         json.dumps(t.verify_name_on_connect))
    if security.access_control:
        text = Path(security.access_control).read_text()
        try:
            cfg.insert_json5("access_control", text)
        except zenoh.ZError as exc:
            first = str(exc).splitlines()[0]
            raise TaticError(f"access control file {security.access_control} is not a valid "
                             f"Zenoh access_control section: {first}") from None
    return cfg


def open_session(listen: Sequence[str] = (), connect: Sequence[str] = (),
                 security: Security = LOOPBACK_ONLY, *, timestamping: bool = False,
                 mode: str = "peer"):
    import zenoh

    try:
        return zenoh.open(session_config(listen, connect, security, timestamping=timestamping,
                                         mode=mode))
    except zenoh.ZError as exc:
        raise TaticError(f"cannot open the Zenoh session ({exc}); is the port free?") from None


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def endpoint(port: int, proto: str = "tcp") -> str:
    return f"{proto}/127.0.0.1:{port}"
