"""`tatic replay`: run the daemon's own pipeline offline on a recording's state and task.

The recorded `{prefix}/state` messages (raw tatic.state/1) and `{prefix}/task` messages are
fed, in arrival order, through `Daemon.feed_state` / `Daemon.feed_task`: the very code the
running daemon executes per message, minus the Zenoh queue and the timer thread. For the same
model and config the intent stream comes out identical to the recorded one, apart from the
wall-clock field `latency_ms` and the per-start `stream` id. That holds when the recorded
daemon saw every state message in that order, which is the case for lockstep robots (the
simulator's default). A realtime recording with queue drops or stale holds (timer-driven)
replays what the daemon should have seen, so it can differ there; `compare` says where.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tatic.errors import TaticError
from tatic.record.mcap_file import RAW_STATE_ENCODING, read, read_metadata

# latency_ms is wall-clock time; stream is drawn afresh at every daemon start.
WALL_CLOCK_FIELDS = ("latency_ms", "stream")


@dataclass
class ReplayResult:
    prefix: str
    model_id: str
    states: int
    recorded: list[dict[str, Any]]
    replayed: list[dict[str, Any]]
    mismatches: list[str] = field(default_factory=list)

    @property
    def identical(self) -> bool:
        return not self.mismatches


def _strip(ev: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in ev.items() if k not in WALL_CLOCK_FIELDS}


def compare(recorded: list[dict[str, Any]], replayed: list[dict[str, Any]]) -> list[str]:
    """Where two intent streams differ, ignoring wall-clock fields (empty: identical)."""
    out = []
    for i, (a, b) in enumerate(zip(recorded, replayed, strict=False)):
        a, b = _strip(a), _strip(b)
        if a != b:
            keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            out.append(f"event {i} (seq {a.get('seq')}): differs in {', '.join(keys)}")
    if len(recorded) != len(replayed):
        out.append(f"{len(recorded)} events recorded, {len(replayed)} replayed")
    return out


def _robot_overrides(prefix: str) -> dict[str, Any]:
    parts = prefix.split("/")
    if len(parts) == 2 and parts[0] == "tatic" and parts[1]:
        return {"robot": parts[1]}
    return {"prefix": prefix}


def offline_daemon(path: str | Path, config: str | None = None, engine: str | None = None,
                   model: str | None = None, base: type | None = None) -> tuple[Any, str]:
    """A daemon configured as the recording's was (its engine and model, from the metadata,
    unless overridden), with no network: feed it with `feed_state` / `feed_task`. `base`: a
    subclass of `Daemon` to build (it may hook `emit` or `_semantic`). Returns it and the
    recording's prefix."""
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon

    meta = read_metadata(path)
    prefix = meta.get("prefix", "tatic/arm0")
    svc: dict[str, Any] = {**_robot_overrides(prefix), "log_events": ""}
    # The daemon's own choice, when the recording names it (the demo does), unless overridden.
    eng = engine or ("model" if model else None) or meta.get("engine") or None  # a named
    # model is run even where the recording's engine was the rule baseline
    mdl = model if model is not None else (meta.get("model") or None)
    if eng:
        svc["engine"] = eng
    if mdl:
        svc["model"] = mdl
    cfg = load_config(config, {"service": svc, "ros2": {"enabled": False}})
    return (base or Daemon)(cfg), prefix


def feed(d: Any, path: str | Path, prefix: str) -> tuple[int, list[dict[str, Any]]]:
    """The recording's task and raw state messages through `d`, in arrival order; returns the
    number of state messages and the recorded intent events."""
    states = 0
    recorded: list[dict[str, Any]] = []
    state_key, task_key, intent_key = (f"{prefix}/{k}" for k in ("state", "task", "intent"))
    for m in read(path, [state_key, task_key, intent_key]):
        if m.topic == state_key and m.encoding == RAW_STATE_ENCODING:
            d.feed_state(m.data)
            states += 1
        elif m.topic == task_key:
            d.feed_task(m.data)
        elif m.topic == intent_key:
            try:
                recorded.append(json.loads(m.data))
            except ValueError:
                raise TaticError(f"{path}: a recorded intent event is not JSON") from None
    if states == 0:
        raise TaticError(f"{path} holds no {state_key} messages to replay")
    return states, recorded


def replay(path: str | Path, config: str | None = None, engine: str | None = None,
           model: str | None = None) -> ReplayResult:
    from tatic.daemon.service import Daemon
    from tatic.protocol import wire

    replayed: list[dict[str, Any]] = []

    class Offline(Daemon):
        def emit(self, *args: Any, **kw: Any) -> dict[str, Any]:
            ev = super().emit(*args, **kw)
            replayed.append(json.loads(wire.dumps(ev)))
            return ev

    d, prefix = offline_daemon(path, config, engine, model, Offline)
    states, recorded = feed(d, path, prefix)
    return ReplayResult(prefix, d.engine.model_id, states, recorded, replayed,
                        compare(recorded, replayed))
