"""Print tatic's intent events with plain eclipse-zenoh: no tatic import needed.

    python examples/intent_subscriber.py [tcp/127.0.0.1:7447] [arm0]

Connects to the daemon's loopback endpoint with multicast scouting off (tatic's network rule)
and prints one line per event of `tatic/<robot>/intent` (schema tatic.intent/1, docs/daemon.md).
"""

import json
import sys
import time

import zenoh


def main() -> None:
    endpoint = sys.argv[1] if len(sys.argv) > 1 else "tcp/127.0.0.1:7447"
    robot = sys.argv[2] if len(sys.argv) > 2 else "arm0"
    if not endpoint.startswith("tcp/127."):
        sys.exit("use a loopback endpoint, e.g. tcp/127.0.0.1:7447")
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("transport/shared_memory/enabled", "false")  # as tatic's sessions
    cfg.insert_json5("listen/endpoints", "[]")
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))

    def show(sample: zenoh.Sample) -> None:
        ev = json.loads(sample.payload.to_bytes())
        p = ev["params"]
        shown = {k: v for k, v in p.items() if v is not None}
        print(f"[{ev['seq']:4d}] t={ev['stamp']:8.3f}s {ev['phase']:>9} {ev['operator']:<6} "
              f"conf={ev['confidence']:.2f} q={ev['query']} {shown}", flush=True)

    with zenoh.open(cfg) as session:
        session.declare_subscriber(f"tatic/{robot}/intent", show)
        print(f"listening on tatic/{robot}/intent via {endpoint} (Ctrl-C to stop)", flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
