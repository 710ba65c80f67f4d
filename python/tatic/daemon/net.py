"""Zenoh sessions on loopback only: multicast scouting off, explicit tcp/127.0.0.1 endpoints."""

from __future__ import annotations

import json
import socket
from collections.abc import Sequence

from tatic.errors import TaticError


def check_endpoint(ep: str) -> str:
    """Only tcp/127.x.x.x:PORT is accepted: tatic never sends traffic off this machine."""
    ok = ep.startswith("tcp/127.") and ep.rsplit(":", 1)[-1].isdigit()
    if not ok:
        raise TaticError(f"endpoint {ep!r} is not allowed: use tcp/127.0.0.1:PORT (loopback)")
    return ep


def session_config(listen: Sequence[str] = (), connect: Sequence[str] = ()):
    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("peer"))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps([check_endpoint(e) for e in listen]))
    cfg.insert_json5("connect/endpoints", json.dumps([check_endpoint(e) for e in connect]))
    return cfg


def open_session(listen: Sequence[str] = (), connect: Sequence[str] = ()):
    import zenoh

    try:
        return zenoh.open(session_config(listen, connect))
    except zenoh.ZError as exc:
        raise TaticError(f"cannot open the Zenoh session ({exc}); is the port free?") from None


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"
