"""`tatic replay FILE --connect EP`: a recording's state fed to a running daemon over Zenoh.

The replayer stands where the robot stood: it puts the recorded `{prefix}/task` and raw
`{prefix}/state` messages, in arrival order and byte for byte, on the daemon's keys, and
collects what the daemon publishes on `{prefix}/intent`. Two paces:

- `lockstep`: after each state message it waits for the daemon's heartbeat that acknowledges
  the message's last record (`ack`, as a lockstep robot does), so the daemon processes
  every message, in order, whatever the machine's load. A task message that changes the task
  is confirmed through the daemon's status (`task_id`) before the next state, as the simulator
  does at its start. For a freshly started daemon with the recorded config, engine and model,
  the intent stream comes out as recorded (apart from `latency_ms` and `stream`).
- `realtime`: the state messages go out at the pace of the robot's clock (their records'
  `stamp`, times `1/speed`), the task messages in their recorded place between them, with no
  waiting on the daemon: what a live robot's stream looks like to it. The daemon may then drop
  (a full queue) or hold on stale state, so the stream can differ; the comparison says where.

Either way the daemon is the real one, with its own outputs (commands, contact, ROS 2 topics
with `[ros2] enabled = true`): a recording can drive a ROS 2 system's view of a session.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tatic.errors import TaticError
from tatic.record.mcap_file import RAW_STATE_ENCODING, read, read_metadata
from tatic.record.replay import compare

PACES = ("auto", "lockstep", "realtime")


@dataclass
class LiveResult:
    prefix: str
    pace: str
    model_id: str | None  # the running daemon's engine, from its status
    states: int
    recorded: list[dict[str, Any]]
    replayed: list[dict[str, Any]]
    fresh: bool  # the daemon had processed no state before the replay
    wall_s: float
    unacked: int  # lockstep: state messages the daemon heard but did not acknowledge
    mismatches: list[str] = field(default_factory=list)

    @property
    def identical(self) -> bool:
        return not self.mismatches


class _Daemon:
    """What the replayer hears from the daemon: intent events and heartbeat acks."""

    def __init__(self, z: Any, prefix: str) -> None:
        from tatic.protocol import wire

        self._wire = wire
        self.z, self.prefix = z, prefix
        self.events: list[dict[str, Any]] = []
        self.acks: list[int] = []
        self.cv = threading.Condition()
        self.subs = [z.declare_subscriber(f"{prefix}/intent", self._on_intent),
                     z.declare_subscriber(f"{prefix}/command", self._on_command)]

    def _on_intent(self, sample: Any) -> None:
        try:
            ev = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        with self.cv:
            self.events.append(ev)
            self.cv.notify_all()

    def _on_command(self, sample: Any) -> None:
        msg = self._wire.parse_command(sample.payload.to_bytes())
        if msg is None or msg["kind"] != "heartbeat" or "ack" not in msg:
            return
        with self.cv:
            self.acks.append(int(msg["ack"]))
            self.cv.notify_all()

    def status(self, timeout: float = 1.0) -> dict[str, Any] | None:
        try:
            for r in self.z.get(f"{self.prefix}/status", timeout=timeout):
                if r.ok is not None:
                    doc = json.loads(r.ok.payload.to_bytes())
                    if isinstance(doc, dict):
                        return doc
        except Exception:  # no queryable yet: zenoh raises or answers nothing
            return None
        return None

    def wait_ack(self, seq: int, since: int, timeout: float) -> bool:
        """An ack of `seq` among the acks heard after the first `since`."""
        deadline = time.monotonic() + timeout
        with self.cv:
            while seq not in self.acks[since:]:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.cv.wait(left)
        return True

    def wait_quiet(self, quiet_s: float, at_least: int, timeout: float) -> None:
        """Until no event has come for `quiet_s` with `at_least` in, or for `3 quiet_s` with
        fewer (a daemon that emits fewer than recorded), or `timeout`."""
        deadline = time.monotonic() + timeout
        with self.cv:
            n, last = len(self.events), time.monotonic()
            while time.monotonic() < deadline:
                self.cv.wait(0.05)
                now = time.monotonic()
                if len(self.events) != n:
                    n, last = len(self.events), now
                elif now - last >= (quiet_s if n >= at_least else 3 * quiet_s):
                    return

    def wait_received(self, target: int, timeout: float) -> None:
        """Until the daemon's status counts `target` state records received (it counts and
        processes a message under one lock), or `timeout`."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            st = self.status()
            if st is not None and int((st.get("counters") or {}).get("received", 0)) >= target:
                return
            time.sleep(0.05)

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()


def _last_seq(payload: bytes) -> int | None:
    """The seq a lockstep daemon acknowledges after this state message: its last record that
    passes the wire checks (None: nothing in it is processed, so no ack comes)."""
    from tatic.protocol import wire

    try:
        recs = wire.decode_state(payload)
    except wire.DecodeError:
        return None
    _, ok = wire.check(recs)
    return int(recs["seq"][ok][-1]) if ok.any() else None


def _n_records(payload: bytes) -> int:
    from tatic.protocol import wire

    try:
        return len(wire.decode_state(payload))
    except wire.DecodeError:
        return 0


def _first_stamp(payload: bytes) -> float | None:
    from tatic.protocol import wire

    try:
        recs = wire.decode_state(payload)
    except wire.DecodeError:
        return None
    return float(recs["stamp"][0]) if len(recs) else None


def _lockstep_recording(payload: bytes) -> bool:
    from tatic.protocol import wire

    try:
        recs = wire.decode_state(payload)
    except wire.DecodeError:
        return False
    return bool(len(recs)) and bool(int(recs["flags"][0]) & wire.FLAG_LOCKSTEP)


def live_replay(path: str | Path, listen: list[str], connect: list[str],
                pace: str = "auto", speed: float = 1.0, timeout_s: float = 20.0,
                quiet_s: float = 1.0, progress: Any = None) -> LiveResult:
    """Feed the recording to the daemon reachable on `listen`/`connect` and compare its intent
    stream with the recorded one. `pace` auto: lockstep for a lockstep robot's recording (its
    records carry the lockstep flag), else realtime."""
    from tatic.protocol import wire
    from tatic.protocol.net import open_session

    if pace not in PACES:
        raise TaticError(f"--pace must be one of {', '.join(PACES)}")
    if not speed > 0:
        raise TaticError("--speed must be > 0")
    meta = read_metadata(path)
    prefix = meta.get("prefix", "tatic/arm0")
    state_key, task_key, intent_key = (f"{prefix}/{k}" for k in ("state", "task", "intent"))
    msgs = list(read(path, [state_key, task_key, intent_key]))
    recorded: list[dict[str, Any]] = []
    for m in msgs:
        if m.topic == intent_key:
            try:
                recorded.append(json.loads(m.data))
            except ValueError:
                raise TaticError(f"{path}: a recorded intent event is not JSON") from None
    feed = [m for m in msgs if m.topic == task_key
            or (m.topic == state_key and m.encoding == RAW_STATE_ENCODING)]
    states = sum(m.topic == state_key for m in feed)
    if states == 0:
        raise TaticError(f"{path} holds no {state_key} messages to replay")
    lockstep_rec = _lockstep_recording(next(m.data for m in feed if m.topic == state_key))
    if pace == "auto":
        pace = "lockstep" if lockstep_rec else "realtime"
    elif pace == "lockstep" and not lockstep_rec:
        # A daemon acknowledges only a lockstep robot's messages, and holds a realtime one
        # whose state goes stale on the wall clock: waiting on it would change what it does.
        raise TaticError(f"{path} is a realtime robot's recording: replay it with --pace "
                         "realtime (the daemon acknowledges only lockstep robots)")

    z = open_session(listen, connect)
    lis = _Daemon(z, prefix)
    try:
        pub = z.declare_publisher(state_key)
        deadline = time.monotonic() + timeout_s
        st = lis.status()
        while st is None:
            if time.monotonic() > deadline:
                raise TaticError(f"no daemon answered on {prefix}/status within {timeout_s:.0f} "
                                 f"s (is `tatic daemon` running on that endpoint and prefix?)")
            time.sleep(0.1)
            st = lis.status()
        counters = st.get("counters") or {}
        fresh = int(counters.get("processed", 0)) == 0
        target = int(counters.get("received", 0)) + sum(
            _n_records(m.data) for m in feed if m.topic == state_key)
        model_id = st.get("model_id")
        if progress:
            progress(f"tatic replay: daemon {model_id} on {prefix}"
                     + ("" if fresh else " (it has processed state before: its event seq and "
                        "mission go on from there, so the stream will differ)")
                     + f"; {states} state messages, {pace}"
                     + (f" x{speed:g}" if pace == "realtime" and speed != 1 else ""))
        confirmed = st.get("task_id")
        unacked = 0
        t0 = time.monotonic()
        anchor: tuple[float, float] | None = None  # (wall, robot clock) the pace runs from
        for m in feed:
            stamp = _first_stamp(m.data) if pace == "realtime" and m.topic == state_key \
                else None
            if stamp is not None:
                # The robot's clock sets the pace (a lockstep recording's arrival times are
                # the simulator's speed, not the robot's); a clock that steps back (a robot
                # restart) starts the pace afresh.
                if anchor is None or stamp < anchor[1]:
                    anchor = (time.monotonic(), stamp)
                due = anchor[0] + (stamp - anchor[1]) / speed
                if due > time.monotonic():
                    time.sleep(due - time.monotonic())
            if m.topic == task_key:
                z.put(task_key, m.data)
                tid = wire.task_id(m.data)
                if pace == "lockstep" and tid != confirmed:
                    _await_task(lis, tid, timeout_s)
                    confirmed = tid
                continue
            with lis.cv:
                since = len(lis.acks)
            pub.put(m.data)
            last = _last_seq(m.data) if pace == "lockstep" else None
            if last is not None and not lis.wait_ack(last, since, timeout_s):
                with lis.cv:
                    heard = len(lis.acks) > since
                if not heard:
                    raise TaticError(f"the daemon stopped answering (no heartbeat for "
                                     f"{timeout_s:.0f} s after state seq {last})")
                unacked += 1  # it lives, but skipped these records (duplicates, out of order)
        # Realtime: the daemon may still be working through its queue. Then the events in
        # flight.
        lis.wait_received(target, max(timeout_s, 10 * (time.monotonic() - t0)))
        lis.wait_quiet(quiet_s, len(recorded), timeout_s)
        wall = time.monotonic() - t0
        with lis.cv:
            replayed = list(lis.events)
    finally:
        lis.close()
        z.close()
    return LiveResult(prefix, pace, model_id, states, recorded, replayed, fresh, wall,
                      unacked, compare(recorded, replayed))


def _await_task(lis: _Daemon, task_id: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        st = lis.status()
        if st is not None and st.get("task_id") == task_id:
            return
        if time.monotonic() > deadline:
            raise TaticError(f"the daemon did not take the recorded task within {timeout_s:.0f} "
                             "s (its status never showed that task_id)")
        time.sleep(0.05)
