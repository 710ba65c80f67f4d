"""Bad input never stops a thread: drops counted per kind, logged once per kind, rate-limited.

Every key a process reads (state, task and status queries on the daemon; commands on a robot)
is parsed defensively. What cannot be used is dropped here: the count goes into the process's
status, and one line goes to the log the first time a kind is dropped and then at most once
per `interval_s` per kind, with the number dropped in between, so a flood of garbage can
neither fill the log nor hide.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any, TextIO

from tatic.protocol import wire


class DropLog:
    def __init__(self, name: str, interval_s: float = 10.0, stream: TextIO | None = None) -> None:
        self.name = name
        self.interval_s = interval_s
        self.stream = stream
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self._last_log: dict[str, float] = {}
        self._unlogged: dict[str, int] = {}
        self.lines = 0  # log lines written (tests read it: the rate limit is a property)

    def drop(self, kind: str, why: str) -> None:
        """Count one dropped `kind` message; log it unless this kind was logged recently."""
        now = time.monotonic()
        with self._lock:
            n = self._counts.get(kind, 0) + 1
            self._counts[kind] = n
            last = self._last_log.get(kind)
            if last is not None and now - last < self.interval_s:
                self._unlogged[kind] = self._unlogged.get(kind, 0) + 1
                return
            skipped = self._unlogged.pop(kind, 0)
            self._last_log[kind] = now
            self.lines += 1
        more = f" (+{skipped} more since the last line)" if skipped else ""
        try:
            print(f"{self.name}: dropped a bad {kind} message: {why[:200]}{more}; "
                  f"{n} {kind} drop(s) so far (logged at most every {self.interval_s:g} s)",
                  file=self.stream or sys.stderr, flush=True)
        except (OSError, ValueError):  # a closed or broken log stream must not stop a thread
            pass

    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)


def read_command(sample: Any) -> tuple[dict[str, Any] | None, str]:
    """A robot's command callback (a Zenoh sample, or the payload's bytes), totally: the
    parsed command (`wire.parse_command`) or None with why, never an exception (a sample
    whose payload cannot be read included), so nothing raised in Zenoh's thread can stop
    the command stream."""
    try:
        raw = sample if isinstance(sample, bytes) else sample.payload.to_bytes()
        msg = wire.parse_command(raw)
    except Exception as exc:
        return None, f"{type(exc).__name__}: {exc}"
    return msg, "" if msg is not None else "not a well-formed tatic.command/1"
