"""MCAP files of a tatic session (the `mcap` library): one channel per key, JSON + JSON Schema.

Channels, for prefix `tatic/arm0`:

- `tatic/arm0/state`, encoding `tatic.state/1`: each state message as received, raw (what
  replay reads);
- `tatic/arm0/state/json`: each record of it as JSON (for Foxglove's plots);
- `tatic/arm0/command`, `/intent`, `/contact`, `/task`: JSON, the messages as received;
- `tatic/arm0/status`: JSON, the daemon's status, polled.

Every message's log time is the wall clock when it arrived, made strictly increasing so that
log-time order is arrival order; its publish time is the robot's clock where the message has
one (`stamp`). Metadata `tatic` names the recorder and, from the demo, the daemon's engine.
"""

from __future__ import annotations

import json
import struct
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tatic.errors import TaticError
from tatic.record import schemas

RAW_STATE_ENCODING = "tatic.state/1"
KINDS = ("state", "command", "intent", "contact", "task", "status")
# The state's JSON copy is for looking at: 1e-6 (rad, N m, m) is below any arm sensor's noise.
_DIGITS = 6


def _require_mcap() -> None:
    try:
        import mcap  # noqa: F401
    except ModuleNotFoundError:
        raise TaticError("recordings need the mcap library: pip install mcap") from None


def state_records_json(payload: bytes) -> list[bytes]:
    """The JSON display copy of a tatic.state/1 message: one document per record."""
    from tatic.protocol import wire

    recs = wire.decode_state(payload)
    out = []
    for r in recs:
        doc: dict[str, Any] = {"seq": int(r["seq"]), "stamp": float(r["stamp"]),
                               "flags": int(r["flags"]), "segment": int(r["segment"])}
        for name in ("q", "qd", "tau", "x_ref", "v_ref", "p_ee", "quat_ee"):
            doc[name] = [round(float(x), _DIGITS) for x in r[name]]
        doc["sigma"] = round(float(r["sigma"]), _DIGITS)
        doc["speed"] = round(float(r["speed"]), _DIGITS)
        out.append(wire.dumps(doc))
    return out


class McapRecorder:
    """Writes messages by key; thread-safe (Zenoh delivers on its own threads)."""

    def __init__(self, path: str | Path, prefix: str,
                 metadata: dict[str, str] | None = None) -> None:
        _require_mcap()
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.prefix = prefix.rstrip("/")
        self._fh = self.path.open("wb")
        self._w = Writer(self._fh)
        self._w.start(profile="", library="tatic")
        self._w.add_metadata("tatic", {"prefix": self.prefix, "recorder": "tatic",
                                       **(metadata or {})})
        self._channels: dict[str, int] = {}
        self._lock = threading.Lock()
        self._last_ns = 0
        self._seq = 0
        self.counts: dict[str, int] = {}
        self.closed = False

    def _channel(self, topic: str, encoding: str, schema: dict[str, Any] | None) -> int:
        ch = self._channels.get(topic)
        if ch is None:
            sid = 0 if schema is None else self._w.register_schema(
                name=str(schema.get("$id", topic)), encoding="jsonschema",
                data=json.dumps(schema).encode())
            ch = self._w.register_channel(topic=topic, message_encoding=encoding, schema_id=sid)
            self._channels[topic] = ch
        return ch

    def _add(self, topic: str, encoding: str, schema: dict[str, Any] | None, data: bytes,
             log_ns: int, pub_ns: int) -> None:
        ch = self._channel(topic, encoding, schema)
        self._seq += 1
        self._w.add_message(channel_id=ch, log_time=log_ns, data=data, publish_time=pub_ns,
                            sequence=self._seq)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def write(self, key: str, payload: bytes) -> None:
        """One message as received on `key` (which must lie under the prefix)."""
        kind = key[len(self.prefix) + 1:] if key.startswith(self.prefix + "/") else key
        with self._lock:
            if self.closed:
                return
            now = max(time.time_ns(), self._last_ns + 1)
            self._last_ns = now
            if kind == "state":
                from tatic.protocol import wire

                try:
                    docs = state_records_json(payload)
                except wire.DecodeError:
                    docs = []
                stamp_ns = _stamp_ns(docs[0]) if docs else now
                self._add(key, RAW_STATE_ENCODING, None, payload, now, stamp_ns)
                for d in docs:
                    self._add(key + "/json", "json", schemas.STATE_JSON, d, now, _stamp_ns(d))
                return
            self._add(key, "json", schemas.for_channel(kind), payload, now,
                      _stamp_ns(payload, now))

    def close(self) -> None:
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._w.finish()
            self._fh.close()


def _stamp_ns(doc: bytes, default: int = 0) -> int:
    try:
        stamp = json.loads(doc).get("stamp")
    except (ValueError, AttributeError):
        return default
    return int(round(float(stamp) * 1e9)) if isinstance(stamp, (int, float)) and stamp >= 0 \
        else default


@dataclass(frozen=True)
class Message:
    topic: str
    encoding: str
    log_time: int
    data: bytes


def read_metadata(path: str | Path) -> dict[str, str]:
    _require_mcap()
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    p = Path(path)
    try:
        with p.open("rb") as fh:
            for m in make_reader(fh).iter_metadata():
                if m.name == "tatic":
                    return dict(m.metadata)
    except OSError as exc:
        raise TaticError(f"cannot read {p}: {exc.strerror}") from None
    except (McapError, ValueError, struct.error, EOFError) as exc:
        raise TaticError(f"{p} is not a readable MCAP file ({exc})") from None
    return {}


def read(path: str | Path, topics: list[str] | None = None) -> Iterator[Message]:
    """The recording's messages in arrival order."""
    _require_mcap()
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    p = Path(path)
    try:
        fh = p.open("rb")
    except OSError as exc:
        raise TaticError(f"cannot read {p}: {exc.strerror}") from None
    with fh:
        try:
            reader = make_reader(fh)
            for _, ch, msg in reader.iter_messages(topics=topics, log_time_order=True):
                yield Message(ch.topic, ch.message_encoding, msg.log_time, bytes(msg.data))
        except (McapError, ValueError, struct.error, EOFError) as exc:
            raise TaticError(f"{p} is not a readable MCAP file ({exc})") from None
