"""A Zenoh router for a cell: `python -m tatic.daemon.router [--listen tcp/127.0.0.1:7447]`.

Several arms, one prefix each (`tatic/{robot}`), their daemons and every subscriber connect to
one router as Zenoh clients (`[network] mode = "client"`) instead of to each other
(docs/reliability.md, "A cell through one router"). This
is Zenoh's own router, run from Python with tatic's network policy (multicast scouting off,
explicit endpoints, loopback unless configured otherwise), for machines without `zenohd`;
`configs/router.json5` is the same thing for `zenohd -c`.

Access control. `--access-control FILE` (or `access_control` in the `[network]` table of
`--config FILE`, the daemon's table) applies a Zenoh access-control section on the router:
it then decides which client may put which key into the cell (`configs/acl.router.example.json5`:
state only from the robot, task only from the perception, command/intent/contact only from
the daemon, everyone read-only otherwise). On loopback it is optional. A router that listens
or connects beyond loopback (`allow_remote`, tls/ endpoints, as for the daemon) must have
one, and it must deny by default: a router is where a rogue publisher would reach every arm.
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from tatic import config as tconfig
from tatic.daemon.config import NetworkConfig
from tatic.errors import TaticError
from tatic.protocol.net import check_endpoint, is_loopback, open_session, session_config


@dataclasses.dataclass(frozen=True)
class RouterConfig:
    network: NetworkConfig = dataclasses.field(default_factory=NetworkConfig)


def load_router_config(path: str | None, listen: Sequence[str] | None,
                       access_control: str | None) -> NetworkConfig:
    """The router's [network] table (a file, then the command line over it), checked."""
    data = tconfig.load_toml(path) if path else {}
    net = tconfig.from_dict(RouterConfig, data).network
    if listen:
        net = dataclasses.replace(net, listen=tuple(listen))
    if access_control:
        net = dataclasses.replace(net, access_control=access_control)
    for ep in net.listen:
        check_endpoint(ep, net.security, listen=True)
    for ep in net.connect:
        check_endpoint(ep, net.security)
    remote = [ep for ep in (*net.listen, *net.connect)
              if not is_loopback(ep.partition("/")[2].rpartition(":")[0])]
    if remote:
        if not net.access_control:
            raise TaticError(f"the router is reachable beyond loopback ({', '.join(remote)}) "
                             "but has no access control: set [network] access_control (a "
                             "Zenoh access_control file that denies by default, e.g. "
                             "configs/acl.router.example.json5)")
        acl = session_config((), (), net.security, mode="router")
        if acl.get_json("access_control/enabled") != "true" or \
                acl.get_json("access_control/default_permission") != '"deny"':
            raise TaticError(f"access control file {net.access_control}: a router reachable "
                             "beyond loopback needs enabled: true and default_permission: "
                             "\"deny\"")
    return net


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tatic.daemon.router",
                                 description="a Zenoh router for a tatic cell (loopback)")
    ap.add_argument("--listen", action="append", metavar="tcp/127.0.0.1:PORT",
                    help="listen endpoint (repeatable; default tcp/127.0.0.1:7447)")
    ap.add_argument("--config", metavar="FILE",
                    help="a TOML file with a [network] table, as the daemon's")
    ap.add_argument("--access-control", metavar="FILE",
                    help="a Zenoh access_control section (JSON5) to enforce on the router")
    args = ap.parse_args(argv)
    try:
        if args.config and not Path(args.config).is_file():
            raise TaticError(f"config file not found: {args.config}")
        net = load_router_config(args.config, args.listen, args.access_control)
        z = open_session(net.listen, net.connect, net.security, mode="router")
    except TaticError as exc:
        print(f"tatic router: error: {exc}", file=sys.stderr)
        return 2
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    acl = f"; access control {net.access_control}" if net.access_control else ""
    print(f"tatic router: listening on {', '.join(net.listen)}{acl}", flush=True)
    done.wait()
    z.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
