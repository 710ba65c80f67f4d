"""A Zenoh router for a cell: `python -m tatic.daemon.router [--listen tcp/127.0.0.1:7447]`.

Several arms, one prefix each (`tatic/{robot}`), their daemons and every subscriber connect to
one router as Zenoh clients (`[network] mode = "client"`) instead of to each other
(docs/reliability.md, "A cell through one router"). This
is Zenoh's own router, run from Python with tatic's network policy (multicast scouting off,
explicit endpoints, loopback unless configured otherwise), for machines without `zenohd`;
`configs/router.json5` is the same thing for `zenohd -c`.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

from tatic.daemon.net import open_session
from tatic.errors import TaticError


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tatic.daemon.router",
                                 description="a Zenoh router for a tatic cell (loopback)")
    ap.add_argument("--listen", action="append", metavar="tcp/127.0.0.1:PORT",
                    help="listen endpoint (repeatable; default tcp/127.0.0.1:7447)")
    args = ap.parse_args(argv)
    listen = args.listen or ["tcp/127.0.0.1:7447"]
    try:
        z = open_session(listen, (), mode="router")
    except TaticError as exc:
        print(f"tatic router: error: {exc}", file=sys.stderr)
        return 2
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    print(f"tatic router: listening on {', '.join(listen)}", flush=True)
    done.wait()
    z.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
