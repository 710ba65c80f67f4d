"""What a real arm's driver publishes to and consumes from tatic: a skeleton (numpy + zenoh).

Replace the three `robot_*` functions with your robot SDK. Everything else is the contract:

State, `tatic/<robot>/state`, 1 kHz, little-endian records of 320 bytes (tatic.state/1):
  magic u32 = 0x31535454, version u16 = 1, ndof u16 = 7, seq u64 (+1 per sample),
  stamp f64 (s, your robot clock, strictly increasing), flags u32 (1 hold, 2 watchdog hold,
  4 moving, 8 lockstep), segment i32 (the path segment you execute, -1 none),
  q[7] rad, qd[7] rad/s, tau[7] N m, x_ref[3] m, v_ref[3] m/s, sigma, speed, p_ee[3] m,
  quat_ee[4] (w, x, y, z). World frame, z up, SI units.
  Sign convention of tau: the torque the joints apply, with M qdd + h = tau + tau_ext, so an
  external push f on the arm gives tau_ext = J^T f (f points the way the person pushes). A
  Franka-style "torque the robot exerts on the environment" reading must be negated.

Commands, `tatic/<robot>/command`, JSON tatic.command/1 (kinds path, speed, hold, resume,
heartbeat). You own IK and control: follow `path` (waypoints p, sigma, t; a new `segment` id
starts from t = 0, the same id updates the geometry at your current sigma), scale time by
`speed`, stand still on `hold` with the controller active, and hold on your own when no
command (heartbeats included, >= 10 Hz) arrives for 200 ms or the token
`tatic/<robot>/alive/daemon` disappears. Your robot's own safety layer stays in charge:
tatic is not a safety-rated system.
"""

import json
import time

import numpy as np
import zenoh

ROBOT, ENDPOINT, WATCHDOG_S = "arm0", "tcp/127.0.0.1:7447", 0.2
STATE = np.dtype([
    ("magic", "<u4"), ("version", "<u2"), ("ndof", "<u2"), ("seq", "<u8"), ("stamp", "<f8"),
    ("flags", "<u4"), ("segment", "<i4"), ("q", "<f8", 7), ("qd", "<f8", 7), ("tau", "<f8", 7),
    ("x_ref", "<f8", 3), ("v_ref", "<f8", 3), ("sigma", "<f8"), ("speed", "<f8"),
    ("p_ee", "<f8", 3), ("quat_ee", "<f8", 4)])
assert STATE.itemsize == 320


def robot_read() -> dict:
    """Your SDK: measured joints, velocities, torques and the TCP pose."""
    return {"q": np.zeros(7), "qd": np.zeros(7), "tau": np.zeros(7), "p_ee": np.zeros(3),
            "quat_ee": np.array([1.0, 0.0, 0.0, 0.0])}


def robot_follow(path: dict | None, speed: float, hold: bool) -> dict:
    """Your executor: advance along the path (IK + controller); report the reference."""
    return {"x_ref": np.zeros(3), "v_ref": np.zeros(3), "sigma": 0.0}


def main() -> None:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/endpoints", json.dumps([ENDPOINT]))
    state = {"path": None, "speed": 1.0, "hold": False, "last": time.monotonic()}

    def on_command(sample: zenoh.Sample) -> None:
        msg = json.loads(sample.payload.to_bytes())
        if msg.get("schema") != "tatic.command/1":
            return
        state["last"] = time.monotonic()
        kind = msg["kind"]
        if kind == "path":
            state["path"] = msg
        elif kind == "speed":
            state["speed"] = min(max(float(msg["scale"]), 0.0), 1.0)
        elif kind in ("hold", "resume"):
            state["hold"] = kind == "hold"

    with zenoh.open(cfg) as z:
        pub = z.declare_publisher(f"tatic/{ROBOT}/state")
        z.declare_subscriber(f"tatic/{ROBOT}/command", on_command)
        z.liveliness().declare_token(f"tatic/{ROBOT}/alive/robot")
        rec = np.zeros(1, STATE)
        rec["magic"], rec["version"], rec["ndof"] = 0x31535454, 1, 7
        t0, seq = time.monotonic(), 0
        while True:
            watchdog = time.monotonic() - state["last"] > WATCHDOG_S
            ref = robot_follow(state["path"], state["speed"], state["hold"] or watchdog)
            meas = robot_read()
            r = rec[0]
            r["seq"], r["stamp"] = seq, time.monotonic() - t0
            r["flags"] = (1 if state["hold"] else 0) | (2 if watchdog else 0)
            r["segment"] = state["path"]["segment"] if state["path"] else -1
            for k, v in {**meas, **ref}.items():
                r[k] = v
            r["speed"] = state["speed"]
            pub.put(rec.tobytes())
            seq += 1
            time.sleep(max(0.0, t0 + seq * 1e-3 - time.monotonic()))


if __name__ == "__main__":
    main()
