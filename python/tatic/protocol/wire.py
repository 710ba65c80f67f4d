"""Wire formats: the binary robot state, and the JSON commands, intent and contact messages.

State (`{prefix}/state`, robot -> daemon), format `tatic.state/1`. A message is one or more
fixed-size little-endian records back to back (a 1 kHz driver sends one per sample; a
lockstep simulator sends a semantic step's worth at once). Each record, for n = 7 joints:

    offset size type     field
    0      4    u32      magic 0x31535454 ("TTS1" in memory order)
    4      2    u16      version = 1
    6      2    u16      ndof = 7
    8      8    u64      seq: +1 per sample, never repeats (a restart starts a new stream)
    16     8    f64      stamp: robot clock, s, strictly increasing
    24     4    u32      flags: bit0 holding, bit1 watchdog hold, bit2 moving,
                               bit3 lockstep (virtual clock)
    28     4    i32      segment: id of the path segment being executed (-1: none)
    32     56   f64[7]   q         measured joint positions, rad
    88     56   f64[7]   qd        joint velocities (the robot's own filtered estimate), rad/s
    144    56   f64[7]   tau_meas  measured joint torques, N m, sign: M qdd + h = tau + tau_ext
    200    24   f64[3]   x_ref     reference TCP position, world, m
    224    24   f64[3]   v_ref     reference TCP velocity, world, m/s (after speed scaling)
    248    8    f64      sigma     phase of the executed segment in [0, 1]
    256    8    f64      speed     speed scale the robot applies now
    264    24   f64[3]   p_ee      measured TCP position, world, m
    288    32   f64[4]   quat_ee   measured TCP orientation, w x y z
    320                            record size

`decode_state` is one `np.frombuffer` call over the whole message; validation is vectorized.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.taxonomy import OPERATORS

STATE_MAGIC = 0x31535454
STATE_VERSION = 1
NDOF = 7
COMMAND_SCHEMA = "tatic.command/1"
INTENT_SCHEMA = "tatic.intent/1"
CONTACT_SCHEMA = "tatic.contact/1"
STATUS_SCHEMA = "tatic.status/1"
COMMAND_KINDS = ("path", "speed", "hold", "resume", "heartbeat")
PHASES = ("commit", "revise", "update", "release", "uncertain", "resume")

FLAG_HOLD = 1
FLAG_WATCHDOG = 2
FLAG_MOVING = 4
FLAG_LOCKSTEP = 8  # the robot runs on a virtual clock: no wall-clock watchdog applies


def state_dtype(ndof: int = NDOF) -> np.dtype:
    return np.dtype([
        ("magic", "<u4"), ("version", "<u2"), ("ndof", "<u2"), ("seq", "<u8"),
        ("stamp", "<f8"), ("flags", "<u4"), ("segment", "<i4"),
        ("q", "<f8", (ndof,)), ("qd", "<f8", (ndof,)), ("tau", "<f8", (ndof,)),
        ("x_ref", "<f8", (3,)), ("v_ref", "<f8", (3,)), ("sigma", "<f8"), ("speed", "<f8"),
        ("p_ee", "<f8", (3,)), ("quat_ee", "<f8", (4,)),
    ])


STATE_DTYPE = state_dtype()
STATE_SIZE = STATE_DTYPE.itemsize
_FLOAT_FIELDS = ("stamp", "q", "qd", "tau", "x_ref", "v_ref", "sigma", "speed", "p_ee",
                 "quat_ee")


def empty_states(n: int) -> NDArray[Any]:
    rec = np.zeros(n, STATE_DTYPE)
    rec["magic"] = STATE_MAGIC
    rec["version"] = STATE_VERSION
    rec["ndof"] = NDOF
    rec["segment"] = -1
    rec["speed"] = 1.0
    rec["quat_ee"][:, 0] = 1.0
    return rec


def encode_state(rec: NDArray[Any]) -> bytes:
    return np.ascontiguousarray(rec, STATE_DTYPE).tobytes()


class DecodeError(ValueError):
    """The message as a whole is unusable (wrong size); counted as malformed."""


def decode_state(payload: bytes | bytearray | memoryview) -> NDArray[Any]:
    """One vectorized call: bytes -> structured array of records (no copy)."""
    if len(payload) == 0 or len(payload) % STATE_SIZE:
        raise DecodeError(f"state message of {len(payload)} bytes is not a whole number of "
                          f"{STATE_SIZE}-byte records")
    return np.frombuffer(payload, dtype=STATE_DTYPE)


_HEADER_WORD = STATE_MAGIC | (STATE_VERSION << 32) | (NDOF << 48)  # bytes 0-7 as one u64
_WORDS = STATE_SIZE // 8


def check(rec: NDArray[Any]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """(header_ok, valid) per record, vectorized over the raw 8-byte words: the header is
    one u64 compare, finiteness one isfinite over every float field (word 2: stamp; words
    4..39: q .. quat_ee)."""
    words = np.ascontiguousarray(rec).view("<u8").reshape(-1, _WORDS)
    header = words[:, 0] == _HEADER_WORD
    f = words.view("<f8")
    finite = np.isfinite(f[:, 2]) & np.isfinite(f[:, 4:]).all(axis=1)
    return header, header & finite


def valid_mask(rec: NDArray[Any]) -> NDArray[np.bool_]:
    """Header and finiteness checks per record (ordering is checked by the consumer)."""
    return check(rec)[1]


# ---------------------------------------------------------------------- JSON messages
def _clean(x: Any) -> Any:
    """JSON-safe: numpy to Python, non-finite floats to null (JSON has no NaN)."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def task_id(payload: bytes | str) -> str:
    """The id of a `tatic.task/1` message as sent: the status reports the id of the task the
    daemon holds, so that a robot process can tell its own task from one a previous process
    left there."""
    raw = payload.encode() if isinstance(payload, str) else bytes(payload)
    return hashlib.sha256(raw).hexdigest()[:16]


def dumps(msg: dict[str, Any]) -> bytes:
    return json.dumps(_clean(msg), separators=(",", ":"), allow_nan=False).encode()


def command(kind: str, seq: int, stamp: float, robot: str, **body: Any) -> dict[str, Any]:
    if kind not in COMMAND_KINDS:
        raise ValueError(f"unknown command kind {kind!r}")
    return {"schema": COMMAND_SCHEMA, "robot": robot, "seq": int(seq), "stamp": float(stamp),
            "kind": kind, **body}


INT32_MAX = 2**31 - 1
MAX_COMMAND_BYTES = 1 << 20  # a path of a few hundred waypoints is ~20 kB
MAX_WAYPOINTS = 10_000
MAX_ABS_POSITION = 10.0  # m: no waypoint or zone of a real cell is this far from the base


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _floats(x: Any, shape: tuple[int, ...]) -> NDArray[np.float64] | None:
    """A finite float array of exactly `shape` (-1: any length), or None."""
    if not isinstance(x, list):
        return None
    try:
        raw = np.asarray(x)  # ragged nesting raises; strings, bools, huge ints: other kinds
    except (TypeError, ValueError, OverflowError, RecursionError):
        return None
    if raw.dtype.kind not in "iuf":
        return None
    a = raw.astype(np.float64)
    if a.ndim != len(shape) or any(s >= 0 and s != n for s, n in zip(shape, a.shape,
                                                                      strict=True)):
        return None
    return a if bool(np.all(np.isfinite(a))) else None


def parse_command(payload: bytes | str) -> dict[str, Any] | None:
    """A robot-side parser: None for anything that is not a well-formed tatic.command/1.

    Total: any bytes give a dict or None, never an exception. A dict that comes back holds
    exactly what the robot acts on, checked: finite numbers, arrays of the right shapes,
    positions within MAX_ABS_POSITION, sigma strictly increasing in [0, 1], times
    non-decreasing from 0, a unit-normalisable quaternion, zones of radius in (0, 2) m.
    """
    if len(payload) > MAX_COMMAND_BYTES:
        return None
    try:
        msg = json.loads(payload)
    except (ValueError, UnicodeDecodeError, RecursionError):
        return None
    if not isinstance(msg, dict) or msg.get("schema") != COMMAND_SCHEMA:
        return None
    kind = msg.get("kind")
    if not isinstance(kind, str) or kind not in COMMAND_KINDS:
        return None
    seq = msg.get("seq")
    if not _is_int(seq) or seq < 0 or not _is_num(msg.get("stamp")):
        return None
    if kind == "heartbeat":
        # `ack` is what a lockstep robot waits for; a heartbeat without one is still a
        # heartbeat (the watchdog's), one with a non-integer ack is not.
        if "ack" in msg and not _is_int(msg["ack"]) or \
                "hold" in msg and not isinstance(msg["hold"], bool):
            return None
    elif kind in ("hold", "resume"):
        if not isinstance(msg.get("explicit", False), bool) or \
                not isinstance(msg.get("reason", ""), str):
            return None
    elif kind == "speed":
        s = msg.get("scale")
        if not _is_num(s) or not 0.0 <= float(s) <= 1.0:
            return None
    elif kind == "path":
        return _parse_path(msg)
    return msg


def _parse_path(msg: dict[str, Any]) -> dict[str, Any] | None:
    seg, goal = msg.get("segment"), msg.get("goal", -1)
    # Both go into the robot's own int32 state fields (segment) and logs: a segment past
    # int32 was accepted here and then raised inside the robot's tick (`tatic sim` died).
    if not _is_int(seg) or not 0 <= seg <= INT32_MAX or not _is_int(goal) \
            or not -1 <= goal <= INT32_MAX:
        return None
    sig = _floats(msg.get("sigma"), (-1,))
    if sig is None or not 2 <= sig.size <= MAX_WAYPOINTS:
        return None
    n = sig.size
    t = _floats(msg.get("t"), (n,))
    p = _floats(msg.get("p"), (n, 3))
    quat = _floats(msg.get("quat"), (4,))
    if t is None or p is None or quat is None:
        return None
    if (np.any(np.diff(sig) <= 0) or sig[0] < 0.0 or sig[-1] > 1.0 or t[0] < 0.0
            or np.any(np.diff(t) < 0) or np.abs(p).max() > MAX_ABS_POSITION
            or not 1e-6 < float(np.linalg.norm(quat)) < 1e6):
        return None
    raw_zones = msg.get("keep_out", [])
    if raw_zones is None:
        raw_zones = []
    if not isinstance(raw_zones, list) or len(raw_zones) > 64:
        return None
    zones = []
    for z in raw_zones:
        if not isinstance(z, dict):
            return None
        c = _floats(z.get("centre"), (3,))
        r = z.get("radius")
        if c is None or np.abs(c).max() > MAX_ABS_POSITION or not _is_num(r) \
                or not 0.0 < float(r) < 2.0:
            return None
        zones.append((c, float(r)))
    out = dict(msg)
    out["sigma"], out["t"], out["p"], out["quat"] = sig, t, p, quat / np.linalg.norm(quat)
    out["keep_out"] = zones
    return out


def intent_event(*, robot: str, seq: int, stamp: float, phase: str, operator: str,
                 probs: NDArray[np.float64], params: dict[str, Any],
                 contact: dict[str, Any] | None, query: int, latency_ms: float,
                 **extra: Any) -> dict[str, Any]:
    """`tatic.intent/1` exactly as DESIGN.md specifies (extra keys are additive)."""
    if phase not in PHASES:
        raise ValueError(f"unknown phase {phase!r}")
    p = {name: round(float(v), 6) for name, v in zip(OPERATORS, probs, strict=True)}
    full = {"direction": None, "magnitude": None, "speed_scale": None, "safety_radius": None,
            "target": None}
    full.update({k: v for k, v in params.items() if k in full})
    ev = {"schema": INTENT_SCHEMA, "robot": robot, "seq": int(seq), "stamp": float(stamp),
          "phase": phase, "operator": operator, "confidence": p.get(operator, 0.0),
          "probs": p, "params": full, "contact": contact, "query": int(query),
          "latency_ms": round(float(latency_ms), 3)}
    ev.update(extra)
    return ev
