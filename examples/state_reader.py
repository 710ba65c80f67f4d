"""Read a robot's `tatic.state/1` stream with plain eclipse-zenoh and `struct`: no tatic import.

    python examples/state_reader.py [tcp/127.0.0.1:7448] [arm0]
    tatic sim --connect tcp/127.0.0.1:7447 --connect tcp/127.0.0.1:7448   # the robot, linked

It listens on the endpoint, and the robot process connects to it beside the daemon: Zenoh
peers do not forward for each other, so a reader of the state needs its own link to the robot
(as `tatic record` does, docs/daemon.md). Prints one line a second for `tatic/<robot>/state`:
samples received, the last `seq`, `stamp`, flags, joint positions and measured torques. A
driver written in C, C++ or Rust writes the same records; this file is the layout in a form
such a driver can copy (docs/daemon.md, "Wire formats"). tests/test_examples.py checks this
copy against `tatic.protocol.wire`.
"""

import json
import struct
import sys
import time

# tatic.state/1, one record for 7 joints: (field, struct code, count), little-endian, packed.
# A message is one or more records back to back.
FIELDS = (
    ("magic", "I", 1),      # 0x31535454, "TTS1" in memory order
    ("version", "H", 1),    # 1
    ("ndof", "H", 1),       # 7
    ("seq", "Q", 1),        # +1 per sample
    ("stamp", "d", 1),      # robot clock, s
    ("flags", "I", 1),      # 1 holding, 2 watchdog hold, 4 moving, 8 lockstep
    ("segment", "i", 1),    # path segment being executed, -1 none
    ("q", "d", 7),          # rad
    ("qd", "d", 7),         # rad/s
    ("tau", "d", 7),        # measured joint torques, N m
    ("x_ref", "d", 3),      # reference TCP position, world, m
    ("v_ref", "d", 3),      # reference TCP velocity, m/s
    ("sigma", "d", 1),      # phase of the executed segment, [0, 1]
    ("speed", "d", 1),      # speed scale applied now
    ("p_ee", "d", 3),       # measured TCP position, world, m
    ("quat_ee", "d", 4),    # measured TCP orientation, w x y z
)
MAGIC = 0x31535454
RECORD = struct.Struct("<" + "".join(f"{n}{code}" for _, code, n in FIELDS))  # 320 bytes
FLAG_NAMES = ((1, "hold"), (2, "watchdog"), (4, "moving"), (8, "lockstep"))


def decode(payload: bytes) -> list[dict]:
    """Split a state message into records, each a dict of field -> number or tuple."""
    if len(payload) == 0 or len(payload) % RECORD.size:
        raise ValueError(f"{len(payload)} bytes: not a whole number of {RECORD.size}-byte "
                         "records")
    out = []
    for values in RECORD.iter_unpack(payload):
        rec, i = {}, 0
        for name, _, n in FIELDS:
            rec[name] = values[i] if n == 1 else tuple(values[i:i + n])
            i += n
        if rec["magic"] != MAGIC or rec["version"] != 1 or rec["ndof"] != 7:
            raise ValueError("not a tatic.state/1 record for 7 joints")
        out.append(rec)
    return out


def main() -> None:
    endpoint = sys.argv[1] if len(sys.argv) > 1 else "tcp/127.0.0.1:7448"
    robot = sys.argv[2] if len(sys.argv) > 2 else "arm0"
    if not endpoint.startswith("tcp/127."):
        sys.exit("use a loopback endpoint, e.g. tcp/127.0.0.1:7448")
    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("transport/shared_memory/enabled", "false")  # as tatic's sessions
    cfg.insert_json5("listen/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("connect/endpoints", "[]")
    seen = {"n": 0, "last": None}

    def take(sample: "zenoh.Sample") -> None:
        try:
            recs = decode(sample.payload.to_bytes())
        except ValueError as exc:
            print(f"bad state message: {exc}", flush=True)
            return
        seen["n"] += len(recs)
        seen["last"] = recs[-1]

    with zenoh.open(cfg) as session:
        session.declare_subscriber(f"tatic/{robot}/state", take)
        print(f"listening for tatic/{robot}/state on {endpoint} (Ctrl-C to stop)", flush=True)
        try:
            while True:
                time.sleep(1.0)
                r = seen["last"]
                if r is None:
                    continue
                flags = ",".join(name for bit, name in FLAG_NAMES if r["flags"] & bit) or "-"
                q = " ".join(f"{x:+.3f}" for x in r["q"])
                tau = " ".join(f"{x:+.1f}" for x in r["tau"])
                print(f"{seen['n']:6d} samples  seq={r['seq']} t={r['stamp']:.3f}s "
                      f"flags={flags} q=[{q}] tau=[{tau}]", flush=True)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
