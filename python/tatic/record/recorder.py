"""`tatic record`: a Zenoh peer that writes every message under a prefix to MCAP.

It subscribes to `{prefix}/**` (state, command, intent, contact, task; whatever else is put
there goes to a generic JSON channel) and polls the daemon's `{prefix}/status` queryable.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

from tatic.record.mcap_file import McapRecorder


class Recorder:
    def __init__(self, session: Any, prefix: str, out: str | Path,
                 metadata: dict[str, str] | None = None, status_period_s: float = 1.0) -> None:
        self.z = session
        self.prefix = prefix.rstrip("/")
        self.mcap = McapRecorder(out, self.prefix, metadata)
        self.sub = session.declare_subscriber(f"{self.prefix}/**", self._on)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if status_period_s > 0:
            self._thread = threading.Thread(target=self._poll, args=(status_period_s,),
                                            daemon=True, name="tatic-record-status")
            self._thread.start()

    def _on(self, sample: Any) -> None:
        self.mcap.write(str(sample.key_expr), sample.payload.to_bytes())

    def poll_status(self, timeout: float = 2.0) -> dict[str, Any] | None:
        """Ask the daemon for its status once and record the reply (None: no daemon)."""
        for reply in self.z.get(f"{self.prefix}/status", timeout=timeout):
            if reply.ok is not None:
                data = reply.ok.payload.to_bytes()
                self.mcap.write(f"{self.prefix}/status", data)
                try:
                    return dict(json.loads(data))
                except ValueError:
                    return None
        return None

    def _poll(self, period: float) -> None:
        while not self._stop.wait(period):
            self.poll_status()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.sub.undeclare()
        self.mcap.close()
