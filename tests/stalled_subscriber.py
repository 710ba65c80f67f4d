"""A Zenoh subscriber that stalls, for tests/test_stalled_subscriber.py.

`python stalled_subscriber.py MODE ENDPOINT KEY [QUERY_KEY]`: a session (peer or client) with
a 4 kB TCP receive buffer subscribes to KEY; its first callback never returns, which blocks the
session's receive task, so nothing more is read from its link and what is sent to it piles up
on the sender's side. Prints `ready`, then `stalled` from inside that callback. With QUERY_KEY
it then also sends queries there as fast as it can (about 2000 a second), whose replies stay
unread: pressure on a daemon that answers them.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

import zenoh

from tatic.protocol.net import session_config


def main() -> None:
    mode, ep, key = sys.argv[1], sys.argv[2], sys.argv[3]
    query_key = sys.argv[4] if len(sys.argv) > 4 else None
    cfg = session_config(connect=[ep], mode=mode)
    cfg.insert_json5("transport/link/tcp/so_rcvbuf", "4096")
    z = zenoh.open(cfg)
    block = threading.Event()

    def stall(_: Any) -> None:
        print("stalled", flush=True)
        block.wait()

    sub = z.declare_subscriber(key, stall)
    print("ready", flush=True)
    n = 0
    while query_key is not None:
        z.get(query_key, handler=lambda _: None)
        n += 1
        if n % 20 == 0:
            time.sleep(0.01)
    block.wait()
    sub.undeclare()


if __name__ == "__main__":
    main()
