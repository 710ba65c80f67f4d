"""`tatic sim`: the MuJoCo arm as a robot process on Zenoh (the default robot of tatic).

It publishes `{prefix}/state` (tatic.state/1, tatic.protocol.wire) and the cell's task, consumes
`{prefix}/command`, and plays a scenario's simulated person. Two clocks:
- realtime: 1 kHz paced to the wall clock, one state record per message (`realtime_batch`);
  behind the clock, the due ticks' records go out together, up to `stride` a message. The
  tick jitter is measured and reported. A watchdog holds the arm when commands (heartbeats
  included) stop for `watchdog_ms` or the daemon's liveliness token disappears. The watchdog
  hold latches: it ends only on an explicit `resume` command, never because commands came
  back (a daemon killed during a person's Stop must not let the arm drive on when it, or
  another, returns).
- lockstep: a virtual clock. The sim sends one semantic step of samples (`stride`) in one
  message and advances only once the daemon has acknowledged the last of them (heartbeat
  `ack`), applying the commands that came before that acknowledgement. Same inputs, same run:
  nothing depends on wall-clock timing. Tests use it.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import zenoh

from tatic.daemon.guard import DropLog, read_command
from tatic.errors import TaticError
from tatic.protocol import wire
from tatic.protocol.net import open_session
from tatic.sim.config import GeneratorConfig
from tatic.sim.config import load_config as load_generator_config
from tatic.sim.person import Person
from tatic.sim.robot.executor import CONTROL_POINTS, Executor, ExecutorConfig
from tatic.sim.robot.human import ScenarioHuman
from tatic.sim.robot.scenario import Scenario
from tatic.sim.robot.sensors import StreamingSensors
from tatic.sim.scene import MAX_COMPONENTS, READY_Q, Scene, build_scene
from tatic.sim.trajectory import IKSolver


@dataclass(frozen=True)
class SimNetConfig:
    connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    listen: tuple[str, ...] = ()


@dataclass(frozen=True)
class SimConfig:
    robot: str = "arm0"
    prefix: str = ""
    mode: str = "lockstep"  # or "realtime"
    stride: int = 20  # samples per lockstep message (one semantic step)
    realtime_batch: int = 1  # realtime: records per state message (Zenoh cost is per message)
    watchdog_ms: float = 200.0  # realtime: hold when no command for this long
    ack_timeout_s: float = 20.0  # lockstep: give up when the daemon does not answer
    seed: int = 0
    hover_height: float = 0.14  # start pose above the current component (m)
    ignore_commands: bool = False  # a control robot: nominal segments only, no adaptation
    network: SimNetConfig = field(default_factory=SimNetConfig)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)

    def validate(self, where: str) -> None:
        if self.mode not in ("lockstep", "realtime"):
            raise TaticError(f"config: {where or 'sim'}.mode must be lockstep or realtime")

    @property
    def key_prefix(self) -> str:
        return self.prefix or f"tatic/{self.robot}"


class RobotProcess:
    def __init__(self, cfg: SimConfig, scenario: Scenario, out_dir: str | Path | None = None,
                 progress: bool = True, generator: GeneratorConfig | None = None,
                 scene: Scene | None = None, cast: list[Person] | None = None) -> None:
        """`generator`, `scene`, `cast`: the benchmark config, its built scene and the
        persons to draw from (the dataset generator's, which keeps one scene per worker and a
        cast per split); by default the shipped config and its ID cast."""
        self.cfg = cfg
        self.sc = scenario
        self.out = Path(out_dir) if out_dir else None
        self.progress = progress
        g = generator or load_generator_config()
        self.gcfg = g
        self.scene = scene or build_scene(g)
        self.dt = g.robot.timestep
        m = self.scene.model
        self.d = mujoco.MjData(m)
        task = scenario.task_message()
        self.task = task
        comps = np.array([c["position"] for c in task["components"]], float)
        start = task["current"] if task["current"] is not None else task["history"][-1]
        p_start = comps[start] + np.array([0.0, 0.0, cfg.hover_height])
        ik = IKSolver(self.scene)
        _, r_ready = ik.fk(READY_Q)
        q0 = READY_Q.copy()
        q0[0] = np.arctan2(p_start[1], p_start[0])
        q0 = ik.solve(p_start, r_ready, q0, iters=300)
        self.d.qpos[:7] = q0
        mujoco.mj_forward(m, self.d)
        for k in range(MAX_COMPONENTS):
            pos = comps[k] + np.array([0, 0, 0.015]) if k < len(comps) else np.array([0, 0, -5])
            self.d.mocap_pos[self.scene.component_mocap[k]] = pos
        hw = task["hw"]
        self.d.mocap_pos[self.scene.hw_mocap] = hw["centre"]
        m.geom_size[self.scene.hw_geom, 0] = hw["radius"]
        self.ex = Executor(self.scene, q0, self.dt, cfg.executor)
        self.human = ScenarioHuman(self.scene, scenario, self.dt, seed=cfg.seed,
                                   human=g.human, cast=cast)
        rng = np.random.default_rng(cfg.seed)
        self.sensors = StreamingSensors(g.sensors, self.dt, rng)
        self.cmds: deque[dict[str, Any]] = deque()
        self.ack = -1
        self.ack_cv = threading.Condition()
        self.last_cmd_wall = time.monotonic()
        self.daemon_alive = False
        self.seq = 0
        self.k = 0
        self.counts = {"commands": 0, "rejected": 0, "ignored": 0, "watchdog_holds": 0,
                       "state_resends": 0}
        self.drops = DropLog("tatic sim")
        self.jitter: list[float] = []
        self.rows: list[np.ndarray] = []
        self.cmd_log: list[dict[str, Any]] = []
        self.idle_since: float | None = None
        self.tail_s = scenario.scenario.tail_s
        self.keep_records = False  # the dataset generator's recording (run_in_process)
        self.records: list[np.ndarray] = []
        self.points: list[np.ndarray] = []

    # ------------------------------------------------------------------ Zenoh side
    def _on_command(self, sample: Any) -> None:
        msg, why = read_command(sample)  # Zenoh's thread (or bytes): total, never raises
        if msg is None:
            self.counts["rejected"] += 1
            self.drops.drop("command", why)
            return
        self.last_cmd_wall = time.monotonic()
        if msg["kind"] == "heartbeat":
            with self.ack_cv:
                self.cmds.append(msg)
                self.ack = max(self.ack, int(msg.get("ack", -1)))
                self.ack_cv.notify_all()
            return
        self.cmds.append(msg)

    def _on_alive(self, sample: Any) -> None:
        import zenoh

        self.daemon_alive = sample.kind == zenoh.SampleKind.PUT

    def _apply_commands(self) -> None:
        ex = self.ex
        while self.cmds:
            msg = self.cmds.popleft()
            kind = msg["kind"]
            if kind == "heartbeat":
                continue
            self.counts["commands"] += 1
            self.cmd_log.append({"t": self.k * self.dt, "kind": kind, "seq": msg["seq"],
                                 **({"segment": msg["segment"], "goal": msg.get("goal")}
                                    if kind == "path" else {}),
                                 **({"scale": msg["scale"]} if kind == "speed" else {}),
                                 **({"explicit": msg.get("explicit") is True}
                                    if kind == "resume" else {})})
            if self.cfg.ignore_commands:
                # A robot that ignores tatic: it runs each planned segment as first sent and
                # nothing else (no deformation, detour, speed, hold, or mid-motion goal change).
                if kind == "path" and msg["segment"] != ex.segment and not ex.moving():
                    msg["keep_out"] = []
                    ex.set_path(msg)
                else:
                    self.counts["ignored"] += 1
                continue
            if kind == "path":
                ex.set_path(msg)
            elif kind == "speed":
                ex.speed_cmd = float(msg["scale"])
            elif kind == "hold":
                ex.hold = True
            elif kind == "resume":
                ex.hold = False
                if msg.get("explicit") is True:  # a person's gesture or an operator's command
                    ex.watchdog = False  # the one way out of a watchdog hold

    # ------------------------------------------------------------------ physics
    def _tick(self) -> np.ndarray:
        m, d, ex = self.scene.model, self.d, self.ex
        t = self.k * self.dt
        ex.step()
        mujoco.mj_step1(m, d)
        hand_v = self._hand_speed()
        act = self.human.step(t, d, ex, hand_v)
        d.qfrc_applied[:] = 0.0
        force = np.zeros(3)
        link = -1
        point = None
        if act is not None:
            body, point, f = act
            mujoco.mj_applyFT(m, d, f, np.zeros(3), point, body, d.qfrc_applied)
            force = f
            link = int(np.flatnonzero(self.scene.link_body == body)[0])
        d.ctrl[:7] = ex.q_ref
        d.ctrl[7:14] = ex.qd_ref
        mujoco.mj_step2(m, d)
        q_true = d.qpos[:7].copy()
        qm, qdm, taum = self.sensors.measure(q_true, d.qfrc_actuator[:7].copy())
        rec = wire.empty_states(1)
        r = rec[0]
        r["seq"] = self.seq
        r["stamp"] = t
        flags = wire.FLAG_LOCKSTEP if self.cfg.mode == "lockstep" else 0
        flags |= wire.FLAG_HOLD if ex.hold else 0
        flags |= wire.FLAG_WATCHDOG if ex.watchdog else 0
        flags |= wire.FLAG_MOVING if ex.moving() else 0
        r["flags"] = flags
        r["segment"] = ex.segment
        r["q"], r["qd"], r["tau"] = qm, qdm, taum
        r["x_ref"], r["v_ref"] = ex.x_ref, ex.v_ref
        r["sigma"], r["speed"] = ex.sigma, ex.speed
        r["p_ee"] = d.site_xpos[self.scene.tcp_site]
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[self.scene.tcp_site])
        r["quat_ee"] = quat
        pts = ex.control_points_of(d)
        zone_r = ex.zones[0][1] if ex.zones else 0.0
        self.rows.append(np.concatenate([
            [t, ex.segment, ex.sigma, ex.speed, float(ex.hold), float(ex.watchdog), link,
             zone_r, ex.goal, ex.arrivals], d.site_xpos[self.scene.tcp_site], ex.x_ref,
            ex.x_des, ex.v_ref, force, pts.reshape(-1)]).astype(np.float64))
        if self.keep_records:
            # What a dataset episode stores: the state as sent, and where the person's hand
            # acted (world, NaN when untouched).
            self.records.append(rec)
            self.points.append(point if point is not None else _NAN3)
        self.seq += 1
        self.k += 1
        return rec

    def _hand_speed(self) -> float:
        v = np.zeros(6)
        mujoco.mj_objectVelocity(self.scene.model, self.d, mujoco.mjtObj.mjOBJ_SITE,
                                 self.scene.tcp_site, v, 0)
        return float(np.linalg.norm(v[3:]))

    def finished(self) -> bool:
        t = self.k * self.dt
        if t >= self.sc.scenario.max_time_s:
            return True
        if (self.human.done and not self.ex.moving() and self.ex.arrivals > 0
                and not any(m["kind"] != "heartbeat" for m in self.cmds)):
            self.idle_since = self.idle_since if self.idle_since is not None else t
            return t - self.idle_since >= self.tail_s
        self.idle_since = None
        return False

    # ------------------------------------------------------------------ run
    def run(self) -> dict[str, Any]:
        c = self.cfg
        p = c.key_prefix
        z = open_session(c.network.listen, c.network.connect)
        try:
            # Lockstep has no deadline to keep, so a full transmit queue waits rather than
            # dropping the block the whole run then waits for; real time drops, as a robot's
            # 1 kHz stream must never stall.
            cc = (zenoh.CongestionControl.BLOCK if c.mode == "lockstep"
                  else zenoh.CongestionControl.DROP)
            pub = z.declare_publisher(f"{p}/state", congestion_control=cc)
            self._subs = [z.declare_subscriber(f"{p}/command", self._on_command)]
            self._alive = z.liveliness().declare_subscriber(f"{p}/alive/daemon", self._on_alive,
                                                           history=True)
            token = z.liveliness().declare_token(f"{p}/alive/robot")
            task_json = json.dumps(self.task)
            t_wall0 = time.monotonic()
            if c.mode == "lockstep":
                self._run_lockstep(z, pub, task_json)
            else:
                self._run_realtime(z, pub, task_json)
            wall = time.monotonic() - t_wall0
            token.undeclare()
        finally:
            z.close()
        return self._write(wall)

    def _wait_ack(self, seq: int, pub: Any = None, payload: bytes | None = None) -> bool:
        """Wait for the daemon to acknowledge `seq`. With `payload`, the block is published
        again every RESEND_S without an answer: a block lost on the way (a loaded machine)
        would otherwise stall the lockstep run until the timeout. The daemon drops the copies
        it already has (by seq) and its heartbeats repeat the ack, so a lost ack heals too."""
        start = time.monotonic()
        deadline = start + self.cfg.ack_timeout_s
        resend = start + RESEND_S
        with self.ack_cv:
            while self.ack < seq:
                now = time.monotonic()
                if now >= deadline:
                    return False
                if payload is not None and now >= resend:
                    pub.put(payload)
                    self.counts["state_resends"] += 1
                    resend = now + RESEND_S
                self.ack_cv.wait(min(deadline, resend) - now)
        return True

    def _daemon_has_task(self, z: Any, task_id: str) -> bool:
        """The daemon holds this process's task: the same id, not merely a task (a previous
        process's task stays on a running daemon)."""
        try:
            for r in z.get(f"{self.cfg.key_prefix}/status", timeout=1.0):
                if r.ok is not None and \
                        json.loads(r.ok.payload.to_bytes()).get("task_id") == task_id:
                    return True
        except Exception:  # no daemon yet: zenoh raises or returns nothing
            return False
        return False

    def _run_lockstep(self, z: Any, pub: Any, task_json: str) -> None:
        self._lockstep(_ZenohLink(self, z, pub), task_json)

    def run_in_process(self, daemon: Any) -> dict[str, Any]:
        """Lockstep against a `tatic.daemon.service.Daemon` in this process, with no network:
        the same task, state and command messages (the same bytes) go between the two as
        over Zenoh, each state message processed before the next (`Daemon.feed_state`). Same
        inputs, same run as the two-process lockstep (tests/test_demo.py)."""
        if self.cfg.mode != "lockstep":
            raise TaticError("an in-process run is lockstep")
        also = daemon.outlet  # whoever else listens (the events and contacts, for a report)

        def outlet(key: str, payload: bytes) -> None:
            if key == "command":
                self._on_command(payload)
            if also is not None:
                also(key, payload)

        daemon.outlet = outlet
        self.daemon_alive = True
        t_wall0 = time.monotonic()
        try:
            self._lockstep(_InProcessLink(self, daemon), json.dumps(self.task))
        finally:
            daemon.outlet = also
        return self._write(time.monotonic() - t_wall0)

    def _lockstep(self, link: Any, task_json: str) -> None:
        c = self.cfg
        # Start: the task, confirmed by the daemon's status, before the clock starts, so the
        # run does not depend on how fast the daemon came up (same inputs, same run).
        deadline = time.monotonic() + c.ack_timeout_s
        task_id = wire.task_id(task_json)
        while True:
            link.put_task(task_json)
            if link.has_task(task_id):
                break
            if time.monotonic() > deadline:
                raise TaticError(f"no daemon on {c.key_prefix} took the task within "
                                 f"{c.ack_timeout_s:.0f} s (is `tatic daemon` running?)")
        # Then one step at rest; the daemon answers it with the first path.
        while True:
            recs = np.concatenate([self._tick() for _ in range(c.stride)])
            payload = wire.encode_state(recs)
            link.put_state(payload)
            if not link.wait_ack(int(recs["seq"][-1]), payload):
                raise TaticError(f"no answer from a daemon on {c.key_prefix} within "
                                 f"{c.ack_timeout_s:.0f} s (is `tatic daemon` running?)")
            if any(m["kind"] == "path" for m in self.cmds):
                break
            if time.monotonic() > deadline:
                raise TaticError("the daemon answered but sent no path: did it get the task?")
            link.idle()
        last_report = 0.0
        while not self.finished():
            self._apply_commands()
            recs = np.concatenate([self._tick() for _ in range(c.stride)])
            payload = wire.encode_state(recs)
            link.put_state(payload)
            if not link.wait_ack(int(recs["seq"][-1]), payload):
                self.ex.watchdog = True
                self.counts["watchdog_holds"] += 1
                raise TaticError("the daemon stopped answering (lockstep ack timeout)")
            t = self.k * self.dt
            if self.progress and t - last_report >= 2.0:
                last_report = t
                print(f"sim: t={t:5.1f} s  corrections done {len(self.human.log)}/"
                      f"{len(self.sc.correction)}", flush=True)
        self._apply_commands()

    def _run_realtime(self, z: Any, pub: Any, task_json: str) -> None:
        c = self.cfg
        t0 = time.monotonic()
        task_every = 500
        wd = c.watchdog_ms / 1000.0
        batch: list[np.ndarray] = []
        while not self.finished():
            if self.k % task_every == 0 and self.ex.segment < 0:
                z.put(f"{c.key_prefix}/task", task_json)
            self._apply_commands()
            now = time.monotonic()
            bad = (now - self.last_cmd_wall > wd) or not self.daemon_alive
            # Armed once a daemon has spoken (before that there is no path to follow);
            # latched until a `resume` (_apply_commands).
            if bad and self.counts["commands"] > 0 and not self.ex.watchdog:
                self.counts["watchdog_holds"] += 1
                self.ex.watchdog = True
            due = t0 + self.k * self.dt
            while True:
                now = time.monotonic()
                if now >= due:
                    break
                if due - now > 0.0015:
                    time.sleep(due - now - 0.001)
            self.jitter.append(now - due)
            batch.append(self._tick())
            # Behind the clock (the process was descheduled), the ticks that are due run back
            # to back: their records go out together, up to one semantic step a message,
            # rather than as a burst of one-record puts that Zenoh's queue (drop, never block)
            # sheds at the source (seen as `lost` at the daemon, on a loaded machine).
            behind = time.monotonic() >= t0 + self.k * self.dt
            if len(batch) >= c.realtime_batch and not (behind and len(batch) < c.stride):
                pub.put(wire.encode_state(np.concatenate(batch)))
                batch.clear()
            if self.progress and self.k % 2000 == 0:
                print(f"sim: t={self.k * self.dt:5.1f} s  corrections done "
                      f"{len(self.human.log)}/{len(self.sc.correction)}", flush=True)
        if batch:
            pub.put(wire.encode_state(np.concatenate(batch)))

    def _write(self, wall: float) -> dict[str, Any]:
        rows = np.asarray(self.rows)
        j = np.asarray(self.jitter) * 1e3
        summary = {
            "mode": self.cfg.mode, "samples": int(self.k), "sim_time_s": self.k * self.dt,
            "wall_s": wall, "realtime_factor": self.k * self.dt / max(wall, 1e-9),
            "counts": self.counts, "ignore_commands": self.cfg.ignore_commands,
            "jitter_ms": None if j.size == 0 else {
                "p50": float(np.percentile(j, 50)), "p99": float(np.percentile(j, 99)),
                "max": float(j.max()), "late_over_1ms": int(np.sum(j > 1.0))},
            "corrections": self.human.log, "scenario": self.sc.scenario.name,
            "scripted": [c.operator for c in self.sc.correction],
            "recoveries": self.human.recoveries,
            "task": self.task, "commands": self.cmd_log,
            # The nominal of every segment as first received (what the person saw coming), so
            # the executed path can be compared with it afterwards.
            "first_paths": {str(k): np.round(v, 5).tolist()
                            for k, v in self.ex.first_path.items()},
            "first_sigma": {str(k): np.round(v, 6).tolist()
                            for k, v in self.ex.first_sigma.items()},
            "control_points": [{"name": n, "radius": r} for n, r in CONTROL_POINTS],
        }
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(self.out / "sim_log.npz", rows=rows.astype(np.float32),
                                columns=np.array(LOG_COLUMNS))
            (self.out / "sim.json").write_text(json.dumps(summary, indent=1))
        return summary


RESEND_S = 1.0  # lockstep: publish a block again after this long without its ack
_NAN3 = np.full(3, np.nan)


class _ZenohLink:
    """Lockstep over Zenoh: to a `tatic daemon` in another process."""

    def __init__(self, proc: RobotProcess, z: Any, pub: Any) -> None:
        self.proc, self.z, self.pub = proc, z, pub

    def put_task(self, task_json: str) -> None:
        self.z.put(f"{self.proc.cfg.key_prefix}/task", task_json)
        time.sleep(0.1)

    def has_task(self, task_id: str) -> bool:
        return self.proc._daemon_has_task(self.z, task_id)

    def put_state(self, payload: bytes) -> None:
        self.pub.put(payload)

    def wait_ack(self, seq: int, payload: bytes) -> bool:
        return self.proc._wait_ack(seq, self.pub, payload)

    def idle(self) -> None:
        time.sleep(0.05)


class _InProcessLink:
    """Lockstep with a Daemon object in this process: a message is processed when put, so
    its acknowledgement (a heartbeat command, through the daemon's outlet) has come back
    by the time `wait_ack` looks."""

    def __init__(self, proc: RobotProcess, daemon: Any) -> None:
        self.proc, self.daemon = proc, daemon

    def put_task(self, task_json: str) -> None:
        self.daemon.feed_task(task_json.encode())

    def has_task(self, task_id: str) -> bool:
        return bool(self.daemon.task_id == task_id)

    def put_state(self, payload: bytes) -> None:
        self.daemon.feed_state(payload)

    def wait_ack(self, seq: int, payload: bytes) -> bool:
        return self.proc.ack >= seq

    def idle(self) -> None:
        pass

LOG_COLUMNS = (["t", "segment", "sigma", "speed", "hold", "watchdog", "human_link", "zone_r",
                "goal", "arrivals"]
               + [f"ee_{a}" for a in "xyz"] + [f"xref_{a}" for a in "xyz"]
               + [f"xdes_{a}" for a in "xyz"] + [f"vref_{a}" for a in "xyz"]
               + [f"force_{a}" for a in "xyz"]
               + [f"cp{i}_{a}" for i in range(5) for a in "xyz"])
