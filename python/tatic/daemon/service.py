"""The daemon: robot state in, intent events and bounded commands out, over Zenoh.

Threads: Zenoh's own callback threads only enqueue (a bounded queue; what does not fit is
dropped and counted); one worker runs everything else in order: the per-sample checks, and
per semantic step `tatic.pipeline` (the estimator over the step's samples in one
`step_block`, the window's estimate, the features and query monitor, the contact segmenter,
the intent engine and the commit rule: the same object datasets and evaluation run in batch)
and the adaptation layer; a timer thread publishes heartbeats and watches for stale
state. Nothing here imports the simulator.

Bad input on any key is dropped, counted per kind (`drops` in the status) and logged with a
rate limit (tatic.daemon.guard); it never raises in a thread. `supervise` watches the threads:
a worker that dies or stalls is a failure, never a live-looking daemon that does not process:
the robot is told to hold, the status says `failed`, and the process exits non-zero so that
its supervisor (systemd, the launcher) restarts it.
"""

from __future__ import annotations

import contextlib
import json
import math
import queue
import secrets
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tatic.adapt import MotionAdapter, sanitize
from tatic.daemon.config import DaemonConfig
from tatic.daemon.engine import make_engine, model_estimator_config
from tatic.daemon.guard import DropLog
from tatic.daemon.mission import Mission
from tatic.daemon.robots import check_robots, model_robot
from tatic.errors import TaticError
from tatic.estimation.config import load_estimator_config_robot, split_robot
from tatic.features.estimated import load_robot
from tatic.features.online import SemanticInput
from tatic.intent.decision import COMMIT, ONSET, RELEASE, ReviseRule
from tatic.intent.rules import RuleEngine
from tatic.pipeline import Block, Pipeline
from tatic.planner import Task
from tatic.protocol import wire
from tatic.protocol.net import open_session
from tatic.taxonomy import OPERATORS, SWITCH

MAX_TASK_BYTES = 1 << 20  # a task of a dozen components is ~3 kB
TASK_QUEUE = 16  # task messages buffered for the worker (each one is parsed and counted)
EXIT_FAILED = 3  # `tatic daemon` exit code when its own threads failed (a supervisor restarts)


@dataclass
class Counters:
    received: int = 0  # state records seen
    processed: int = 0
    queue_drops: int = 0  # messages the callback could not enqueue
    malformed: int = 0  # messages of a bad size, or records with a bad header
    nonfinite: int = 0
    duplicate: int = 0
    out_of_order: int = 0
    gaps: int = 0  # stamp jumps > stale_ms between consecutive valid samples
    lost: int = 0  # records missing by seq within a stream (lost on the way, or never sent)
    late: int = 0  # processed more than one semantic step after arrival
    semantic_steps: int = 0
    commits: int = 0
    revisions: int = 0
    uncertain: int = 0
    resumes: int = 0
    stale_holds: int = 0
    robot_watchdog_holds: int = 0  # the robot reported its watchdog hold; held until taps
    inherited_holds: int = 0  # a stream began with the robot moving/held on another's path
    stream_restarts: int = 0  # the robot's seq/clock went back and a new stream was adopted
    commands: int = 0


@dataclass
class Episode:
    onset_stamp: float
    onset_wall: float
    operator: str | None = None
    decided: bool = False
    steps: int = 0
    params: dict[str, Any] = field(default_factory=dict)
    contact: dict[str, Any] | None = None
    revise: ReviseRule | None = None  # after the commit: may the decision still change?
    decision_seq: int = -1  # seq of the intent event the robot acts on now


def _pct(v: deque[float], q: float) -> float | None:
    return float(np.percentile(np.asarray(v), q)) if v else None


class Daemon:
    def __init__(self, cfg: DaemonConfig) -> None:
        self.cfg = cfg
        s = cfg.service
        self.prefix = s.key_prefix
        self.robot_model = load_robot(s.robot_model)
        import tatic_core as tc

        # The estimator must produce the features the model was trained on: with no
        # [estimator] table in the config, the model card's estimator config is used (else
        # the shipped one). An explicit table wins, and load() warns if it differs.
        est_robot, user_est = split_robot(dict(cfg.estimator))
        self.engine, reasons = make_engine(cfg, user_est or None)
        self.degraded: dict[str, str] = {f"model{i}": r for i, r in enumerate(reasons)}
        shipped_robot, shipped_est = load_estimator_config_robot(None)
        card_est = model_estimator_config(self.engine)
        # The robot each config was made for: a table that does not say is the user's own,
        # for the robot configured here; a card's is its training robot's.
        self.est_cfg = user_est or card_est or shipped_est
        est_robot = (est_robot or self.robot_model.name) if user_est else \
            (model_robot(self.engine) if card_est else shipped_robot)
        try:
            self.est = tc.ContactEstimator(self.robot_model, self.est_cfg)
        except ValueError as exc:
            if cfg.estimator:
                raise TaticError(f"estimator config rejected: {exc}") from None
            self.degraded["estimator"] = (f"the model's estimator config is not accepted by "
                                          f"this tatic_core ({exc}); shipped config in use")
            self.est_cfg, est_robot = shipped_est, shipped_robot
            self.est = tc.ContactEstimator(self.robot_model, self.est_cfg)
        for key, why in check_robots(self.robot_model.name, est_robot or "unstated robot",
                                     model_robot(self.engine),
                                     s.allow_robot_mismatch).items():
            self.degraded[key] = why
            print(f"tatic daemon: warning: {why}", file=sys.stderr, flush=True)
        spec = self.engine.spec
        self.stride = spec.semantic_stride
        # Estimator -> windows -> features -> segmenter -> engine -> commit rule: one object,
        # the one `tatic.pipeline` runs in batch for datasets and evaluation.
        self.pipe = Pipeline(self.robot_model, self.est, spec, self.engine,
                             self.engine.decision, sanitize=sanitize)
        self.adapter = MotionAdapter(cfg.adapt, cfg.tap,
                                     float(self.est_cfg.get("threshold", 1.5)))
        self.mission: Mission | None = None
        self.task: Task | None = None
        self.task_id: str | None = None  # wire.task_id of the task message held
        self._tasks: deque[bytes] = deque()  # task messages not yet read by the worker
        if s.task_file:
            from pathlib import Path

            try:
                raw = Path(s.task_file).read_bytes()
                self.task = Task.from_json(raw)
                self.task_id = wire.task_id(raw)
            except OSError as exc:
                raise TaticError(f"cannot read task file {s.task_file}: {exc.strerror}") \
                    from None
            except (ValueError, RecursionError):  # not UTF-8, or absurdly nested JSON
                raise TaticError(f"task file {s.task_file} is not a JSON text") from None
            except TaticError as exc:
                raise TaticError(f"task file {s.task_file}: {exc}") from None
        self.q: queue.Queue[tuple[float, bytes]] = queue.Queue(maxsize=s.queue_size)
        self.c = Counters()
        self.lock = threading.Lock()
        self.last_seq: int | None = None
        self.last_stamp: float | None = None
        self.last_rec: Any = None
        self.last_valid_wall = time.monotonic()
        self.lockstep = False
        self.stale_hold = False
        self.fresh_after_stale = 0
        self._resumed_at = -math.inf  # robot stamp of our last resume (taps)
        self._candidate: tuple[int, float, int] | None = None  # a new stream being confirmed
        self.episode: Episode | None = None
        self.intent_seq = 0
        # Additive `stream` field of intent/contact events and the status: new at every start,
        # so a subscriber tells a restart (new stream, seq from 0) from loss (a seq gap).
        self.stream_id = secrets.token_hex(8)
        self.cmd_seq = 0
        self.step_ms: deque[float] = deque(maxlen=5000)
        self.commit_ms: deque[float] = deque(maxlen=1000)
        self.t_start = time.monotonic()
        self.cpu0 = time.process_time()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.drops = DropLog("tatic daemon", s.drop_log_interval_s)
        self.failure: str | None = None  # set once: the daemon no longer processes
        self._worker_beat = time.monotonic()
        self._status_cache: tuple[float, bytes] | None = None
        self.session: Any = None
        self.events_log = open(s.log_events, "a") if s.log_events else None  # noqa: SIM115
        self.last_out: Any = None
        self.ros2: Any = None  # tatic.ros2.outputs.Ros2Outputs when [ros2] is enabled
        # In-process use (no Zenoh session; tatic.sim.robot.inprocess): what the daemon would
        # publish, as (key, payload) with key "command", "intent" or "contact", the same bytes.
        self.outlet: Callable[[str, bytes], None] | None = None

    @property
    def engine(self) -> Any:
        return self._engine

    @property
    def engine_kind(self) -> str:
        """"rule" for the rule baseline, else "model" (what `[revise] engines` names)."""
        return "rule" if isinstance(self._engine, RuleEngine) else "model"

    @engine.setter
    def engine(self, engine: Any) -> None:
        # The pipeline runs the engine: replacing it (a test's scripted engine) replaces it there.
        self._engine = engine
        if hasattr(self, "pipe"):
            self.pipe.set_engine(engine)

    # ------------------------------------------------------------------ Zenoh side
    def start(self) -> None:
        n = self.cfg.network
        hist = self.cfg.service.intent_history
        self.session = open_session(n.listen, n.connect, n.security, timestamping=hist > 0,
                                    mode=n.mode)
        p = self.prefix
        z = self.session
        self.pub_cmd = z.declare_publisher(f"{p}/command")
        if hist > 0:
            # A late or restarted subscriber fetches the last `hist` events (a Zenoh advanced
            # subscriber with history); plain subscribers see an ordinary publisher.
            import zenoh.ext as zext

            self.pub_intent = zext.declare_advanced_publisher(
                z, f"{p}/intent", cache=zext.CacheConfig(max_samples=hist),
                publisher_detection=True)
        else:
            self.pub_intent = z.declare_publisher(f"{p}/intent")
        self.pub_contact = z.declare_publisher(f"{p}/contact")
        self.subs = [z.declare_subscriber(f"{p}/state", self._on_state),
                     z.declare_subscriber(f"{p}/task", self._on_task)]
        self.queryable = z.declare_queryable(f"{p}/status", self._on_status)
        self.token = z.liveliness().declare_token(f"{p}/alive/daemon")
        if self.cfg.ros2.enabled:
            from tatic.ros2.outputs import Ros2Outputs

            self.ros2 = Ros2Outputs(z, self.cfg.ros2, p)
        for fn in (self._worker, self._timer):
            t = threading.Thread(target=fn, daemon=True, name=f"tatic-{fn.__name__}")
            t.start()
            self._threads.append(t)

    # Zenoh's callback threads: never block, never compute, never raise.
    def _on_state(self, sample: Any) -> None:
        try:
            self.q.put_nowait((time.monotonic(), sample.payload.to_bytes()))
        except queue.Full:
            self.c.queue_drops += 1
        except Exception as exc:  # a sample without a readable payload
            self.drops.drop("state", f"unreadable sample ({type(exc).__name__})")

    def _on_task(self, sample: Any) -> None:
        try:
            payload = sample.payload.to_bytes()
        except Exception as exc:
            self.drops.drop("task", f"unreadable sample ({type(exc).__name__})")
            return
        if len(payload) > MAX_TASK_BYTES:
            self.drops.drop("task", f"{len(payload)} bytes (at most {MAX_TASK_BYTES})")
            return
        if len(self._tasks) >= TASK_QUEUE:
            with contextlib.suppress(IndexError):  # the worker may have emptied it just now
                self._tasks.popleft()  # the newest task wins; the oldest unread one is lost
            self.drops.drop("task", f"more than {TASK_QUEUE} task messages unread")
        self._tasks.append(payload)  # parsed by the worker, in order with the state

    def _on_status(self, query: Any) -> None:
        # Whatever the query carries (parameters, a payload) it gets the status. A flood of
        # queries is answered from a cache (dropped by every processed message and task, and
        # at most 50 ms old), so queries faster than the state cannot contend for the lock.
        try:
            now = time.monotonic()
            cached = self._status_cache
            if cached is None or now - cached[0] > 0.05 or self.failure is not None:
                cached = (now, json.dumps(self.status()).encode())
                self._status_cache = cached
            query.reply(f"{self.prefix}/status", cached[1])
        except Exception as exc:
            self.drops.drop("status", f"cannot answer the query ({type(exc).__name__}: {exc})")

    # ------------------------------------------------------------------ supervision
    def thread_failure(self) -> str | None:
        """Why the daemon no longer processes (None: it does): a recorded failure, a thread
        that has died, or a worker that has not come round its loop for `worker_stall_s`."""
        if self.failure is not None:
            return self.failure
        if self._stop.is_set():
            return None
        for t in self._threads:
            if not t.is_alive():
                return f"thread {t.name} has stopped"
        stall = time.monotonic() - self._worker_beat
        if self._threads and stall > self.cfg.service.worker_stall_s:
            return f"worker thread stalled for {stall:.1f} s"
        return None

    def fail(self, why: str) -> None:
        """Hold the robot and mark the daemon failed (idempotent, from any thread, lock-free:
        the failed thread may hold the lock)."""
        if self.failure is not None:
            return
        self.failure = why
        self.degraded["failed"] = why
        print(f"tatic daemon: error: {why}; robot told to hold; exiting", file=sys.stderr,
              flush=True)
        try:
            self.send({"kind": "hold", "reason": "daemon failure"})
        except Exception:  # a closed session: the robot's own watchdog holds it then
            pass

    def supervise(self, done: threading.Event, poll_s: float = 0.05,
                  grace_s: float = 1.0) -> int:
        """Run until `done` (0) or a thread failure (EXIT_FAILED, after `grace_s` during
        which the status still answers `failed`); the daemon is stopped either way."""
        code = 0
        while not done.wait(poll_s):
            why = self.thread_failure()
            if why is not None:
                self.fail(why)
                time.sleep(grace_s)
                code = EXIT_FAILED
                break
        self.stop()
        return code

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        if self.session is not None:
            if self.ros2 is not None:
                self.ros2.close()
            self.token.undeclare()
            self.session.close()
            self.session = None
        if self.events_log:
            self.events_log.close()

    # ------------------------------------------------------------------ status
    def status(self) -> dict[str, Any]:
        if not self.lock.acquire(timeout=0.25):
            # The worker has held its lock for 250 ms: answer what is known without it (a
            # stalled daemon must still say so) rather than block Zenoh's query thread.
            why = self.failure or "the worker has held its lock for more than 250 ms"
            return {"schema": wire.STATUS_SCHEMA, "robot": self.cfg.service.robot,
                    "model_id": self.engine.model_id,
                    "health": "failed" if self.failure is not None else "degraded",
                    "degraded": sorted({*self.degraded.values(), why}),
                    "drops": self.drops.counts(), "counters": dict(self.c.__dict__),
                    "hold": True if self.failure is not None else None}
        try:
            return self._status_locked()
        finally:
            self.lock.release()

    def _status_locked(self) -> dict[str, Any]:
        c = dict(self.c.__dict__)
        up = time.monotonic() - self.t_start
        st = {
            "schema": wire.STATUS_SCHEMA, "robot": self.cfg.service.robot,
            "robot_model": self.robot_model.name,  # the arm it runs ([service] robot_model)
            "model_id": self.engine.model_id, "uptime_s": round(up, 3),
            "stream": self.stream_id,
            # Whole-process CPU time over uptime: the share of one core the daemon uses.
            "cpu_fraction": round((time.process_time() - self.cpu0) / max(up, 1e-9), 4),
            "counters": c,
            "rates_hz": {"state": round(c["processed"] / max(up, 1e-9), 2),
                         "semantic": round(c["semantic_steps"] / max(up, 1e-9), 2)},
            "step_ms": {"p50": _pct(self.step_ms, 50), "p95": _pct(self.step_ms, 95),
                        "p99": _pct(self.step_ms, 99), "max": max(self.step_ms, default=None)},
            "commit_latency_ms": {"p50": _pct(self.commit_ms, 50),
                                  "p95": _pct(self.commit_ms, 95)},
            "degraded": sorted(self.degraded.values()),
            # ok | degraded (running, with the reasons above) | failed (not processing:
            # the process is about to exit non-zero).
            "health": ("failed" if self.failure is not None else
                       "degraded" if self.degraded else "ok"),
            "drops": self.drops.counts(),  # bad messages per key kind, dropped
            "hold": bool(self.adapter.hold.active or self.stale_hold
                         or self.failure is not None),
            "task": self.task is not None,
            "task_id": self.task_id,
            "mission": None if self.mission is None else {
                "phase": self.mission.phase, "segment": self.mission.segment,
                "history": list(self.mission.task.history)},
            "lockstep": self.lockstep,
        }
        return st

    # ------------------------------------------------------------------ publishing
    def _stamp(self) -> float:
        return float(self.last_stamp) if self.last_stamp is not None else 0.0

    def send(self, body: dict[str, Any]) -> None:
        kind = body.pop("kind")
        msg = wire.command(kind, self.cmd_seq, self._stamp(), self.cfg.service.robot, **body)
        self.cmd_seq += 1
        self.c.commands += 1
        if self.session is not None:
            self.pub_cmd.put(wire.dumps(msg))
        if self.outlet is not None:
            self.outlet("command", wire.dumps(msg))

    def emit(self, phase: str, operator: str, probs: Any, params: dict[str, Any],
             contact: dict[str, Any] | None, query: int, latency_ms: float,
             **extra: Any) -> dict[str, Any]:
        ev = wire.intent_event(robot=self.cfg.service.robot, seq=self.intent_seq,
                               stamp=self._stamp(), phase=phase, operator=operator,
                               probs=probs, params=params, contact=contact, query=query,
                               latency_ms=latency_ms, model_id=self.engine.model_id,
                               stream=self.stream_id, **extra)
        self.intent_seq += 1
        data = wire.dumps(ev)
        if self.session is not None:
            self.pub_intent.put(data)
            if self.ros2 is not None:
                self.ros2.intent(data)
        if self.outlet is not None:
            self.outlet("intent", data)
        if self.events_log:
            self.events_log.write(data.decode() + "\n")
            self.events_log.flush()
        return ev

    # ------------------------------------------------------------------ timer thread
    def _timer(self) -> None:
        period = 1.0 / self.cfg.service.heartbeat_hz
        stale = self.cfg.service.stale_ms / 1000.0
        nxt = time.monotonic()
        st_period = self.cfg.ros2.status_period_s
        st_next = nxt + st_period
        while not self._stop.wait(max(0.0, min(nxt - time.monotonic(), stale / 4))):
            now = time.monotonic()
            if self.ros2 is not None and st_period > 0 and now >= st_next:
                # status() takes the lock itself: publish it outside the block below.
                self.ros2.status(json.dumps(self.status()).encode())
                st_next = now + st_period
            with self.lock:
                if (not self.lockstep and self.last_seq is not None and not self.stale_hold
                        and now - self.last_valid_wall > stale):
                    self._enter_stale("no valid state for more than "
                                      f"{self.cfg.service.stale_ms:.0f} ms")
                if now >= nxt:
                    self.send({"kind": "heartbeat", "ack": int(self.last_seq or 0),
                               "hold": bool(self.adapter.hold.active or self.stale_hold
                                            or self.failure is not None)})
                    nxt = now + period

    def _enter_stale(self, why: str) -> None:
        self.stale_hold = True
        self.fresh_after_stale = 0
        self.c.stale_holds += 1
        self.degraded["stale"] = why
        self.send({"kind": "hold", "reason": "stale"})

    # ------------------------------------------------------------------ worker
    def _worker(self) -> None:
        try:
            self._work()
        except BaseException as exc:  # a bug, not bad input: the daemon must not go on
            why = f"worker thread failed: {type(exc).__name__}: {exc}"
            traceback.print_exc(file=sys.stderr)
            self.fail(why)

    def _work(self) -> None:
        while not self._stop.is_set():
            self._worker_beat = time.monotonic()
            if self._tasks:
                with self.lock:
                    self._take_tasks()
            # A lockstep robot waits for every answer: never nap then.
            poll = 0.0 if self.lockstep else self.cfg.service.poll_ms / 1000.0
            try:
                t_in, payload = self.q.get(timeout=0.02) if poll <= 0 else \
                    self.q.get_nowait()
            except queue.Empty:
                if poll > 0:
                    time.sleep(poll)
                continue
            # Drain what has arrived under one lock: at 1 kHz this halves the thread wake-ups
            # (the worker naps `poll_ms` when idle instead of waking per message).
            with self.lock:
                while True:
                    if self._tasks:  # a task sent before this state applies before it
                        self._take_tasks()
                    self._message(t_in, payload)
                    try:
                        t_in, payload = self.q.get_nowait()
                    except queue.Empty:
                        break

    def _take_tasks(self) -> None:
        while self._tasks:
            self._load_task(self._tasks.popleft())

    # ------------------------------------------------------------------ offline feeding
    def feed_task(self, payload: bytes) -> None:
        """Process a `{prefix}/task` message now, in the caller's thread (replay)."""
        with self.lock:
            self._load_task(payload)

    def feed_state(self, payload: bytes) -> None:
        """Process a `{prefix}/state` message now, in the caller's thread (replay): the same
        path as the worker's, without the queue."""
        with self.lock:
            self._message(time.monotonic(), payload)

    def _load_task(self, payload: bytes) -> None:
        self._status_cache = None
        try:
            task = Task.from_json(payload)
        except Exception as exc:  # TaticError, and anything the parser did not foresee
            why = str(exc) if isinstance(exc, TaticError) else f"{type(exc).__name__}: {exc}"
            self.drops.drop("task", why)
            self.degraded["task"] = f"bad task message: {why}"
            return
        self.degraded.pop("task", None)
        # The latest task is the one held; a mission under way goes on with the task it
        # started from (its robot is executing it), and the next mission plans from this one:
        # at once if none is under way, else once the robot's stream restarts (_new_stream).
        self.task, self.task_id = task, wire.task_id(payload)
        if self.mission is None or self.mission.phase in ("idle", "done"):
            self.mission = None
            if self.last_rec is not None:
                self._start_mission(self.last_rec)

    def _start_mission(self, rec: Any) -> None:
        try:
            self._plan_mission(rec)
        except (TaticError, ValueError, ArithmeticError, IndexError, KeyError) as exc:
            # A task that parsed but cannot be planned (degenerate geometry): dropped like a
            # malformed one; the robot gets no path and stays where it is.
            self.drops.drop("task", f"cannot plan it ({type(exc).__name__}: {exc})")
            self.degraded["task"] = f"task rejected by the planner: {exc}"
            self.task = self.task_id = None
            self.mission = None

    def _plan_mission(self, rec: Any) -> None:
        assert self.task is not None
        m = Mission(self.task, self.cfg.planner, self.cfg.adapt, self.cfg.service.dwell_s)
        m.quat = np.asarray(rec["quat_ee"], float)
        # Number this mission's segments after the one the robot reports, never from 1 again:
        # a robot takes a path for the segment it is running as an update that keeps its
        # progress, so a restarted daemon's first path (planned from where the hand is) would
        # be read at the old progress, a jump ahead along the new path on resume.
        m.segment = max(0, int(rec["segment"]))
        self.mission = m
        nxt = m.next_segment(np.asarray(rec["x_ref"], float), float(rec["stamp"]))
        if nxt is not None:
            for cmd in self.adapter.new_path(*nxt, stamp=float(rec["stamp"])):
                self.send(cmd)

    def _message(self, t_in: float, payload: bytes) -> None:
        self._worker_beat = time.monotonic()  # a long drain is progress, not a stall
        self._status_cache = None
        try:
            recs = wire.decode_state(payload)
        except wire.DecodeError as exc:
            self.c.malformed += 1
            self.drops.drop("state", str(exc))
            return
        self.c.received += len(recs)
        header_ok, ok = wire.check(recs)
        if not ok.all():
            bad_header, nonfinite = int((~header_ok).sum()), int((header_ok & ~ok).sum())
            self.c.malformed += bad_header
            self.c.nonfinite += nonfinite
            self.drops.drop("state", f"{bad_header} record(s) with a bad header, {nonfinite} "
                                     f"with NaN/Inf, of {len(recs)}")
        processed_any = False
        for i in np.flatnonzero(ok):
            rec = recs[i]
            seq, stamp = int(rec["seq"]), float(rec["stamp"])
            if self.last_seq is not None:
                if seq == self.last_seq:
                    self.c.duplicate += 1
                    continue
                if seq < self.last_seq or stamp <= float(self.last_stamp or 0.0):
                    if not self._new_stream(seq, stamp):
                        self.c.out_of_order += 1
                        continue
                elif seq > self.last_seq + 1:
                    # A hole shorter than stale_ms is no gap and holds nothing, but samples
                    # were lost: counted, so that "0 samples lost" can be measured.
                    self.c.lost += seq - self.last_seq - 1
                if self.last_stamp is not None and \
                        stamp - self.last_stamp > self.cfg.service.stale_ms / 1000.0:
                    # A hole in the stream: the observer's integration and the window are no
                    # longer valid, so start them afresh, and hold until data is fresh again.
                    self.c.gaps += 1
                    self.pipe.restart_stream()
                    if not self.stale_hold:
                        gap_ms = 1e3 * (stamp - self.last_stamp)
                        self._enter_stale(f"state stream gap of {gap_ms:.0f} ms")
            flags = int(rec["flags"])
            self.lockstep = bool(flags & wire.FLAG_LOCKSTEP)
            if self.last_seq is None and flags & (wire.FLAG_MOVING | wire.FLAG_HOLD) \
                    and not flags & wire.FLAG_WATCHDOG:
                self._inherited_motion(stamp, flags)
            self.last_seq, self.last_stamp, self.last_rec = seq, stamp, rec
            self.last_valid_wall = time.monotonic()
            if flags & wire.FLAG_WATCHDOG:
                # (A robot that has not yet applied our resume still reports it: 0.5 s.)
                if not self.adapter.hold.active and stamp - self._resumed_at > 0.5:
                    self._robot_watchdog(stamp)
            elif "robot_watchdog" in self.degraded:
                del self.degraded["robot_watchdog"]
            self._sample(rec, t_in)
            processed_any = True
        if processed_any and self.lockstep:
            # The lockstep robot advances when it sees its last sample acknowledged.
            self.send({"kind": "heartbeat", "ack": int(self.last_seq),
                       "hold": bool(self.adapter.hold.active or self.stale_hold)})

    def _new_stream(self, seq: int, stamp: float) -> bool:
        """A record behind the stream: out of order, or the first of a new stream (a restarted
        robot counts seq and its clock from 0 again; a clock stepped back). It is adopted
        only after one semantic step of records that continue each other (seq +1, stamp up),
        so a stray or replayed old record can never reset the daemon; until then they count
        as out of order. Adopting restarts the estimator and holds until data is fresh."""
        cand = self._candidate
        if cand is not None and seq == cand[0] + 1 and stamp > cand[1]:
            self._candidate = (seq, stamp, cand[2] + 1)
        else:
            self._candidate = (seq, stamp, 1)
        if self._candidate[2] < self.stride:
            return False
        self._candidate = None
        self.c.stream_restarts += 1
        self.pipe.restart_stream()
        self.pipe.end_episode()
        self.episode = None
        # A restarted robot has lost its path and counts segments afresh: the old mission
        # cannot advance on its state, so the next semantic step plans the held task anew
        # from where the robot is now (a second `tatic sim` on a running daemon).
        self.mission = None
        self._resumed_at = -math.inf
        self.last_seq = self.last_stamp = None
        if not self.stale_hold:
            self._enter_stale("the robot's state stream restarted (seq or clock went back)")
        return True

    def _inherited_motion(self, stamp: float, flags: int) -> None:
        """The first record of a stream (this daemon's start, or an adopted restart) shows the
        robot moving or held on a path this daemon never sent: a previous daemon's, killed or
        hung mid-segment, beside a robot without a latched watchdog (a lockstep robot, another
        driver). A restarted daemon starts in hold: as after a Stop, only the explicit gesture
        (two taps) or an operator's resume lets the arm go on; never state flowing again. (A
        robot that reports its own watchdog hold is handled per record, _robot_watchdog.)"""
        if self.adapter.hold.active:
            return
        self.adapter.hold.engage(stamp)
        self.c.inherited_holds += 1
        what = "moving" if flags & wire.FLAG_MOVING else "held"
        self.degraded["inherited"] = (f"the robot was {what} on a path this daemon did not "
                                      "send (a restart?): held, tap twice to resume")
        self.send({"kind": "hold", "reason": "inherited motion"})

    def _robot_watchdog(self, stamp: float) -> None:
        """The robot reports its own watchdog hold (it lost this daemon, or a previous one):
        hold as after a Stop, so that only the explicit gesture (two taps) or a resume ends
        it; never resume on our own because state flows again."""
        self.adapter.hold.engage(stamp)
        self.c.robot_watchdog_holds += 1
        self.degraded["robot_watchdog"] = ("the robot is in its watchdog hold: tap twice to "
                                           "resume")
        self.send({"kind": "hold", "reason": "robot watchdog"})

    def _sample(self, rec: Any, t_in: float) -> None:
        self.c.processed += 1
        if self.stale_hold:
            self.fresh_after_stale += 1
            if self.fresh_after_stale >= self.stride:
                # Fresh, valid data for a whole semantic step: lift the stale hold (a Stop
                # hold, if any, stays until its taps).
                self.stale_hold = False
                self.degraded.pop("stale", None)
                if not self.adapter.hold.active:
                    self.send({"kind": "resume", "reason": "fresh state"})
        # The pipeline buffers the samples of a semantic step and runs the estimator over
        # them in one step_block (stamped: each sample integrated over its real period, and
        # the estimator restarts itself across a gap). While a Stop hold waits for its taps,
        # the block also gives the per-sample detector statistic the tap detector reads.
        blk = self.pipe.push(float(rec["stamp"]), rec["q"], rec["qd"], rec["tau"],
                             rec["v_ref"], per_sample=self.adapter.hold.active)
        if blk is None:
            return
        self._taps(blk, t_in)
        if time.monotonic() - t_in > self.stride / 1000.0 and not self.lockstep:
            self.c.late += 1
        t0 = time.perf_counter()
        self._semantic(blk.inp, rec, t_in)
        self.step_ms.append(1e3 * (time.perf_counter() - t0))

    def _taps(self, blk: Block, t_in: float) -> None:
        if blk.eta_bars is None or blk.stamps is None:
            return  # no hold when the block ran: nothing to resume
        for stamp, eta_bar in zip(blk.stamps.tolist(), blk.eta_bars.tolist(), strict=True):
            for cmd in self.adapter.sample(stamp, eta_bar):
                self._resumed_at = stamp
                self.degraded.pop("inherited", None)
                # The person's gesture: an explicit resume, the one kind that also ends the
                # robot's latched watchdog hold (an automatic "fresh state" resume does not).
                self.send({**cmd, "explicit": True})
                self.c.resumes += 1
                self.emit("resume", "stop", np.eye(len(OPERATORS))[3], {}, None, 0,
                          1e3 * (time.monotonic() - t_in))

    # ------------------------------------------------------------------ semantic step
    def _contact_json(self, inp: SemanticInput) -> dict[str, Any]:
        names = self.robot_model.link_names
        lk = int(inp.link)
        return {"link": names[lk] if lk >= 0 else None, "link_index": lk,
                "s": float(inp.s) if lk >= 0 else None,
                "force": [float(x) for x in inp.force],
                "point": [float(x) for x in inp.point] if lk >= 0 else None}

    def _semantic(self, inp: SemanticInput, rec: Any, t_in: float) -> None:
        self.c.semantic_steps += 1
        if self.mission is None and self.task is not None:
            self._start_mission(rec)
        m = self.mission
        if m is None:
            self.degraded.setdefault("task", "no task yet (tatic.task/1 on {prefix}/task)")
            return
        seg, sigma = int(rec["segment"]), float(rec["sigma"])
        nxt = m.on_state(seg, sigma, np.asarray(rec["x_ref"], float), float(rec["stamp"]))
        if nxt is not None:
            for cmd in self.adapter.new_path(*nxt, stamp=float(rec["stamp"])):
                self.send(cmd)
        ctx = m.context()
        if ctx is None:
            return
        st = self.pipe.semantic(inp, ctx)
        fs, ev = st.fs, st.event
        contact = live = self._contact_json(inp)
        if ev == ONSET:  # the pipeline has reset the engine and the commit rule
            self.episode = Episode(float(rec["stamp"]), t_in)
        ep = self.episode
        if ep is not None and st.out is not None:
            ep.steps += 1
            if inp.link >= 0:
                ep.contact = contact
            elif ep.contact is not None:
                contact = ep.contact  # events after the push name where it was
            out = st.out
            self.last_out = out
            lat = 1e3 * (time.monotonic() - t_in)
            if self.session is not None or self.outlet is not None:
                cmsg = {
                    "schema": wire.CONTACT_SCHEMA, "robot": self.cfg.service.robot,
                    "stamp": float(rec["stamp"]), "episode_onset": ep.onset_stamp,
                    "stream": self.stream_id,
                    **live, "q": int(fs.q), "valid": out.valid,
                    "probs": {n: round(float(v), 4) for n, v in zip(OPERATORS, out.probs,
                                                                   strict=True)}}
                if self.session is not None:
                    self.pub_contact.put(wire.dumps(cmsg))
                if self.outlet is not None:
                    self.outlet("contact", wire.dumps(cmsg))
                if self.ros2 is not None:
                    self.ros2.contact(cmsg)
            if self.adapter.hold.active and not ep.decided:
                # Contact during a Stop hold is the resume gesture (or the Stop push itself):
                # the tap detector owns it; no new decision is made on it.
                ep.decided = True
            elif not ep.decided:
                # The commit rule's decision (at the release, "uncertain" if none came).
                d = st.decision
                if d is not None:
                    self._decide(d, out, fs, rec, ep, contact, lat)
            elif ep.operator is not None and inp.contact:
                # Updates (and revisions) only while the push lasts: once released, the
                # episode's tail (release_steps) carries no new intent.
                r = None
                if ep.revise is not None and out.valid:
                    f = float(np.linalg.norm(inp.force)) if inp.link >= 0 else None
                    r = ep.revise.step(out.probs, f, inp.link)
                if r is not None:
                    self._revise(r, out, fs, rec, ep, contact, lat)
                    eff = None
                else:
                    eff = self.adapter.update(ep.operator, out, fs.E, sigma)
                if eff is not None and eff.acted:
                    for cmd in eff.commands:
                        self.send(cmd)
                    self.emit("update", ep.operator, out.probs, eff.params, contact, fs.q, lat,
                              onset_stamp=ep.onset_stamp)
            if ev == RELEASE:
                if ep.operator is not None:
                    self.emit("release", ep.operator, out.probs, ep.params, contact, fs.q, lat,
                              onset_stamp=ep.onset_stamp)
                self.adapter.release()
                self.episode = None
        for cmd in self.adapter.tick(self.stride / 1000.0):
            self.send(cmd)

    def _decide(self, d: Any, out: Any, fs: Any, rec: Any, ep: Episode,
                contact: dict[str, Any], lat: float) -> None:
        ep.decided = True
        op = OPERATORS[d.operator]
        if d.kind != COMMIT:
            self.c.uncertain += 1
            self.emit("uncertain", op, d.probs, {}, contact, fs.q, lat,
                      onset_stamp=ep.onset_stamp, acted=False)
            return
        eff = self._act(d.operator, out, fs, rec)
        self.c.commits += 1
        ep.operator = op
        ep.params = eff.params
        self.commit_ms.append(1e3 * (time.monotonic() - ep.onset_wall))
        self.emit("commit", op, d.probs, eff.params, contact, fs.q, lat,
                  onset_stamp=ep.onset_stamp, acted=eff.acted, note=eff.note,
                  segment=self.mission.segment if self.mission else None)
        ep.decision_seq = self.intent_seq - 1  # the event just emitted
        ep.revise = (ReviseRule(self.cfg.revise, OPERATORS, d.operator, d.probs)
                     if self.cfg.revise.applies_to(self.engine_kind) else None)

    def _act(self, k: int, out: Any, fs: Any, rec: Any) -> Any:
        """Adapt the motion to operator k (a commit or a revision): the adapter's effect,
        with a Switch's replan; its commands are sent."""
        m = self.mission
        assert m is not None
        ctx = m.context()
        sigma = float(rec["sigma"])
        eff = self.adapter.commit(OPERATORS[k], out, fs.E, sigma, float(rec["stamp"]),
                                  ctx.hw_centre, ctx.hw_radius, ctx.admissible)
        if k == SWITCH and eff.acted:
            path = m.switch(int(eff.params["target"]), np.asarray(rec["x_ref"], float),
                            float(rec["stamp"]))
            if path is None:
                eff.acted = False
                eff.note = "the planner was already committed"
            else:
                eff.commands = self.adapter.new_path(path, 1.0, stamp=float(rec["stamp"]))
        for cmd in eff.commands:
            self.send(cmd)
        return eff

    def _revise(self, k: int, out: Any, fs: Any, rec: Any, ep: Episode,
                contact: dict[str, Any], lat: float) -> None:
        """The push says something else than what was committed (ReviseRule): the robot
        follows the latest decision (a Stop hold is never lifted this way)."""
        assert ep.operator is not None and ep.revise is not None
        self.adapter.revoke(ep.operator)
        eff = self._act(k, out, fs, rec)
        self.c.revisions += 1
        ep.operator = OPERATORS[k]
        ep.params = eff.params
        self.emit("revise", ep.operator, ep.revise.p_bar, eff.params, contact, fs.q, lat,
                  onset_stamp=ep.onset_stamp, revises=ep.decision_seq, reason=ep.revise.reason,
                  acted=eff.acted,
                  note=eff.note, segment=self.mission.segment if self.mission else None)
        ep.decision_seq = self.intent_seq - 1
