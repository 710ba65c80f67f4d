"""`tatic driver franka`: a Franka FR3 as a tatic robot process, over the real libfranka protocol.

It speaks exactly what `tatic sim` speaks: `{prefix}/state` (tatic.state/1, one record per robot
sample, the robot's own clock as stamp and its 1 ms tick count as seq) out, `{prefix}/command`
(tatic.command/1) in, and the liveliness token `{prefix}/alive/robot`.

Control mode: client-side joint impedance torque control, run by franky (the C++ library on
libfranka) in the arm's 1 kHz loop:

    tau = K (q_ref - q) + D (qd_ref - qd) + coriolis(q, qd)    (the robot adds gravity itself)

with K = `stiffness`, D critical unless set, franky's torque-rate limit and soft joint-limit
repulsion. Python never runs inside that loop: it publishes (q_ref, qd_ref) to the running
motion, which reads the latest one every cycle. The path executor (tatic.drivers.executor: IK,
speed time-warp, hold ramp, CBF) runs in this process's own thread, one executor tick per
robot tick, on the robot's clock. If Python stalls, the loop keeps tracking the last reference,
which is never more than one batch (a few ms of travel) ahead: the arm comes to rest there
with the controller active.

Watchdog: no valid command (heartbeats included) for `watchdog_ms`, or the daemon's liveliness
token gone, latches a hold (the executor ramps to a standstill in `executor.stop_ramp_s`). Only
a `resume` with `"explicit": true` (a person's tap gesture as the daemon reads it, or an
operator's command), once commands are fresh again, releases it; a plain `resume` (the daemon's
own, after its stale hold) leaves the latch in place. After a stall of this
process, the executor advances at most `max_catchup_ms` of robot time per wake-up, so the
reference never jumps ahead to catch up: the path takes that much longer instead.

Faults: a reflex of the arm, a lost connection, or the motion ending on its own stops the
driver: one clear line on stderr, a last state record flagged hold + watchdog (not moving), the
liveliness token withdrawn, and a non-zero exit (3: the arm's reflex, never restart
automatically; 4: connection lost or no robot).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.daemon.guard import DropLog, read_command
from tatic.drivers.executor import Executor, ExecutorConfig, mat_to_quat
from tatic.drivers.fr3 import FR3_BODY_CAPSULES, FR3_Q_MAX, FR3_Q_MIN, FR3_READY_Q, FrankyKinematics
from tatic.errors import TaticError
from tatic.protocol import wire
from tatic.protocol.net import Security, TlsConfig, check_endpoint, open_session

Array = NDArray[np.float64]

EXIT_REFLEX = 3
EXIT_CONNECTION = 4


class DriverFault(TaticError):
    """The arm or its connection stopped the driver; `code` is the process exit status."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class DriverNetConfig:
    """As the daemon's [network] (docs/reliability.md): loopback unless allow_remote with TLS,
    so the daemon may run on another PC than the arm's controller PC."""

    connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    listen: tuple[str, ...] = ()
    allow_remote: bool = False
    tls: TlsConfig = field(default_factory=TlsConfig)
    access_control: str = ""

    @property
    def security(self) -> Security:
        return Security(self.allow_remote, self.tls, self.access_control)

    def validate(self, where: str) -> None:
        for ep in self.listen:
            check_endpoint(ep, self.security, listen=True)
        for ep in self.connect:
            check_endpoint(ep, self.security)


@dataclass(frozen=True)
class CollisionConfig:
    """The arm's own reflex thresholds (libfranka setCollisionBehavior), same in the
    acceleration and nominal phases. Upper: the reflex stops the arm; lower: contact flags only.
    Chosen so that an intended push of up to 30 N anywhere on the arm stays below the upper
    thresholds (margin >= 1.3, docs/franka.md gives the arithmetic; a test checks it)."""

    lower_torque: tuple[float, ...] = (22.0, 22.0, 20.0, 20.0, 6.0, 6.0, 5.0)  # N m
    upper_torque: tuple[float, ...] = (45.0, 45.0, 40.0, 40.0, 12.0, 12.0, 10.0)  # N m
    lower_force: tuple[float, ...] = (45.0, 45.0, 45.0, 12.0, 12.0, 12.0)  # N, N m at the EE
    upper_force: tuple[float, ...] = (90.0, 90.0, 90.0, 25.0, 25.0, 25.0)


@dataclass(frozen=True)
class FrankaConfig:
    robot: str = "arm0"
    prefix: str = ""
    robot_ip: str = ""
    realtime: str = "enforce"  # "ignore" only for a simulator or a kernel without PREEMPT_RT
    connect_timeout_s: float = 5.0
    watchdog_ms: float = 150.0  # + stop_ramp_s (50 ms): at a standstill within 200 ms
    max_catchup_ms: float = 50.0  # robot time the executor may advance per wake-up
    period_ms: float = 2.0  # the executor thread wakes this often (it catches up tick by tick)
    stiffness: tuple[float, ...] = (300.0, 300.0, 300.0, 300.0, 125.0, 75.0, 25.0)  # N m/rad
    max_delta_tau: float = 1.0  # N m per 1 ms cycle: franky's torque-rate limit
    rest: tuple[float, ...] = tuple(float(v) for v in FR3_READY_Q)
    network: DriverNetConfig = field(default_factory=DriverNetConfig)
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    executor: ExecutorConfig = field(
        default_factory=lambda: ExecutorConfig(self_capsules=FR3_BODY_CAPSULES))

    def validate(self, where: str = "driver") -> None:
        if not self.robot_ip:
            raise TaticError("no robot IP: pass --robot-ip (the arm's FCI address)")
        if self.realtime not in ("enforce", "ignore"):
            raise TaticError(f"config: {where}.realtime must be enforce or ignore")
        if len(self.stiffness) != 7 or min(self.stiffness) < 0:
            raise TaticError("config: stiffness needs 7 non-negative values (N m/rad)")
        c = self.collision
        if (len(c.lower_torque), len(c.upper_torque), len(c.lower_force),
                len(c.upper_force)) != (7, 7, 6, 6):
            raise TaticError("config: collision torque thresholds need 7 values, forces 6")
        if not 0 < self.watchdog_ms <= 1000:
            raise TaticError(f"config: {where}.watchdog_ms must be in (0, 1000]")
        if not self.max_catchup_ms >= 1:
            raise TaticError(f"config: {where}.max_catchup_ms must be >= 1")

    @property
    def key_prefix(self) -> str:
        return self.prefix or f"tatic/{self.robot}"


def _franky() -> Any:
    try:
        import franky
    except ImportError:
        raise TaticError("the Franka driver needs franky: pip install 'tatic[franka]'") from None
    return franky


def connect(cfg: FrankaConfig) -> Any:
    """franky.Robot on cfg.robot_ip, or one clear error within connect_timeout_s."""
    franky = _franky()
    rt = (franky.RealtimeConfig.Enforce if cfg.realtime == "enforce"
          else franky.RealtimeConfig.Ignore)
    box: dict[str, Any] = {}

    def attempt() -> None:
        try:
            box["robot"] = franky.Robot(cfg.robot_ip, realtime_config=rt)
        except Exception as exc:  # franky raises its own exception types; one message each
            box["error"] = exc

    # libfranka's connect can block far longer than a person should wait: a daemon thread
    # with a deadline gives one answer in time whatever the network does.
    th = threading.Thread(target=attempt, daemon=True, name="franka-connect")
    th.start()
    th.join(cfg.connect_timeout_s)
    if "robot" in box:
        return box["robot"]
    if "error" in box:
        exc = box["error"]
        if isinstance(exc, franky.RealtimeException):
            raise TaticError(f"{exc} (run on the controller PC's real-time kernel, or set "
                             "realtime = \"ignore\" for a simulator)")
        raise DriverFault(f"no Franka robot at {cfg.robot_ip}: {_line(exc)}", EXIT_CONNECTION)
    raise DriverFault(f"no Franka robot answered at {cfg.robot_ip} within "
                      f"{cfg.connect_timeout_s:.0f} s", EXIT_CONNECTION)


def _line(exc: BaseException) -> str:
    """libfranka's exception text on one line (its reflex message spans two)."""
    return "; ".join(part.strip() for part in str(exc).splitlines() if part.strip())


def _is_reflex(exc: BaseException) -> bool:
    text = str(exc).lower()
    return "reflex" in text or "collision" in text


class FrankaDriver:
    def __init__(self, cfg: FrankaConfig, progress: bool = True) -> None:
        cfg.validate()
        self.cfg = cfg
        self.progress = progress
        self.franky = _franky()
        self.states: deque[tuple[int, Array, Array, Array, Array]] = deque()
        self.cmds: deque[dict[str, Any]] = deque()
        self.last_cmd_wall: float | None = None  # None: no valid command yet
        self.daemon_alive = False
        self.counts = {"commands": 0, "rejected": 0, "watchdog_holds": 0, "states": 0,
                       "robot_gaps": 0, "stalled_ticks": 0, "resume_refused": 0,
                       "resume_not_explicit": 0}
        self.drops = DropLog("tatic driver franka")
        self.tick: int | None = None  # last robot tick the executor has reached
        self.robot: Any = None
        self.motion: Any = None
        self.ex: Executor | None = None
        self.stop = threading.Event()  # set by SIGINT/SIGTERM: a clean stop
        self.last_meas: tuple[int, Array, Array, Array, Array] | None = None

    # ------------------------------------------------------------------ robot side
    def _on_state(self, state: Any, *_: Any) -> None:
        # franky calls this from its callback thread with every control cycle's state; the
        # 1 kHz loop never waits for it. Copy out what the record needs and return.
        self.states.append((int(state.time.to_msec()), np.array(state.q), np.array(state.dq),
                            np.array(state.tau_J), np.array(state.O_T_EE.matrix)))

    def _start_robot(self) -> None:
        f, c = self.franky, self.cfg
        self.robot = connect(c)
        r = self.robot
        if r.has_errors:
            raise DriverFault("the arm reports errors (a reflex?): a person must check it and "
                              "clear them at the arm (Desk) before tatic drives it",
                              EXIT_REFLEX)
        col = c.collision
        r.set_collision_behavior(list(col.lower_torque), list(col.upper_torque),
                                 list(col.lower_force), list(col.upper_force))
        state = r.state
        q0 = np.array(state.q)
        kin = FrankyKinematics(r.model, state.F_T_EE, state.EE_T_K, f.Frame,
                               rest=np.asarray(c.rest, float))
        self.ex = Executor(kin, q0, 1e-3, c.executor)
        self.motion = f.JointImpedanceTrackingMotion(
            stiffness=np.asarray(c.stiffness, float), max_delta_tau=c.max_delta_tau,
            lower_joint_limits=FR3_Q_MIN, upper_joint_limits=FR3_Q_MAX)
        self.motion.set_reference(f.JointReference(q=q0, dq=np.zeros(7)))
        self.motion.register_callback(self._on_state)
        r.move(self.motion, asynchronous=True)
        deadline = time.monotonic() + c.connect_timeout_s
        while not r.is_in_control:
            if time.monotonic() > deadline:
                self._check_robot()  # surfaces the reason the motion did not start
                raise DriverFault("the arm did not accept the joint impedance motion within "
                                  f"{c.connect_timeout_s:.0f} s", EXIT_CONNECTION)
            time.sleep(0.005)

    def _check_robot(self) -> None:
        if self.robot.is_in_control:
            return
        try:
            self.robot.join_motion(0.5)  # the motion is over: this raises its exception, if any
        except Exception as exc:
            if _is_reflex(exc):
                raise DriverFault(f"the arm stopped on its own reflex ({_line(exc)}); a person "
                                  "must check the arm and clear the error; not restarting",
                                  EXIT_REFLEX) from None
            raise DriverFault(f"lost the arm at {self.cfg.robot_ip} ({_line(exc)})",
                              EXIT_CONNECTION) from None
        raise DriverFault(f"the arm's control loop ended on its own at {self.cfg.robot_ip}",
                          EXIT_CONNECTION)

    # ------------------------------------------------------------------ Zenoh side
    def _on_command(self, sample: Any) -> None:
        msg, why = read_command(sample)  # Zenoh's thread: total, never raises
        if msg is None:
            self.counts["rejected"] += 1
            self.drops.drop("command", why)
            return
        self.last_cmd_wall = time.monotonic()
        if msg["kind"] != "heartbeat":
            self.cmds.append(msg)

    def _on_alive(self, sample: Any) -> None:
        import zenoh

        self.daemon_alive = sample.kind == zenoh.SampleKind.PUT

    # ------------------------------------------------------------------ the loop
    def _link_ok(self, now: float) -> bool:
        return (self.last_cmd_wall is not None and self.daemon_alive
                and now - self.last_cmd_wall <= self.cfg.watchdog_ms / 1000.0)

    def _apply_commands(self, now: float) -> None:
        ex = self.ex
        assert ex is not None
        while self.cmds:
            msg = self.cmds.popleft()
            self.counts["commands"] += 1
            if msg["kind"] == "resume":
                if not self._link_ok(now):
                    self.counts["resume_refused"] += 1
                    continue
                if ex.watchdog:
                    if msg.get("explicit") is not True:
                        # The daemon's automatic resume after its own stale hold ("fresh
                        # state") is not a person's decision: the arm stays latched. Only a
                        # person's gesture or an operator's command (explicit) releases it,
                        # the same rule as `tatic sim` (docs/reliability.md).
                        self.counts["resume_not_explicit"] += 1
                        continue
                    ex.watchdog = False
            ex.apply(msg)

    def _watchdog(self, now: float) -> None:
        ex = self.ex
        assert ex is not None
        # Armed once the first valid command has arrived: before that there is no path, and
        # the arm stands still on its own.
        if self.last_cmd_wall is None or ex.watchdog or self._link_ok(now):
            return
        ex.watchdog = True
        ex.hold = True  # latched: only an explicit resume releases it
        self.counts["watchdog_holds"] += 1

    def _records(self, batch: list[tuple[int, Array, Array, Array, Array]]) -> NDArray[Any]:
        """Step the executor to each sample's robot tick; one tatic.state/1 record per sample."""
        ex = self.ex
        assert ex is not None
        recs = wire.empty_states(len(batch))
        keep = np.zeros(len(batch), bool)
        # After a stall of this process the backlog is long: advancing the executor through
        # all of it would jump the reference ahead by the stall's worth of path. It advances
        # at most max_catchup_ms per wake-up instead; the path then just takes that much longer.
        budget = int(self.cfg.max_catchup_ms)
        for i, (tick, q, dq, tau, t_ee) in enumerate(batch):
            if self.tick is None:
                self.tick = tick - 1
            if tick <= self.tick:
                continue  # never twice the same robot tick (seq must increase)
            if tick - self.tick > 1:
                self.counts["robot_gaps"] += 1
            # One executor tick per robot tick: the time warp runs on the robot's clock.
            steps = min(tick - self.tick, budget)
            budget -= steps
            self.counts["stalled_ticks"] += tick - self.tick - steps
            for _ in range(steps):
                ex.step()
            self.tick = tick
            self.last_meas = batch[i]
            keep[i] = True
            r = recs[i]
            r["seq"] = tick
            r["stamp"] = tick * 1e-3
            flags = wire.FLAG_HOLD if ex.hold else 0
            flags |= wire.FLAG_WATCHDOG if ex.watchdog else 0
            flags |= wire.FLAG_MOVING if ex.moving() else 0
            r["flags"] = flags
            r["segment"] = ex.segment
            r["q"], r["qd"], r["tau"] = q, dq, tau
            r["x_ref"], r["v_ref"] = ex.x_ref, ex.v_ref
            r["sigma"], r["speed"] = ex.sigma, ex.speed
            r["p_ee"] = t_ee[:3, 3]
            r["quat_ee"] = mat_to_quat(t_ee[:3, :3])
        return recs[keep]

    def _final_record(self) -> bytes | None:
        """A last record that says: held, by the watchdog, not moving (the daemon must never
        believe the arm moves once the driver is gone)."""
        if self.tick is None or self.ex is None or self.last_meas is None:
            return None
        _, q, dq, tau, t_ee = self.last_meas  # the arm as last measured, nothing made up
        rec = wire.empty_states(1)
        r = rec[0]
        # One tick after the last sample, so that the daemon accepts it (seq increases).
        r["seq"] = self.tick + 1
        r["stamp"] = (self.tick + 1) * 1e-3
        r["flags"] = wire.FLAG_HOLD | wire.FLAG_WATCHDOG
        r["segment"] = self.ex.segment
        r["x_ref"] = self.ex.x_ref
        r["sigma"], r["speed"] = self.ex.sigma, 0.0
        r["q"], r["qd"], r["tau"] = q, dq, tau
        r["p_ee"], r["quat_ee"] = t_ee[:3, 3], mat_to_quat(t_ee[:3, :3])
        return wire.encode_state(rec)

    def run(self, duration_s: float | None = None) -> dict[str, Any]:
        c = self.cfg
        p = c.key_prefix
        z = open_session(c.network.listen, c.network.connect, c.network.security)
        token = None
        pub = None
        t0 = time.monotonic()
        try:
            pub = z.declare_publisher(f"{p}/state")
            self._subs = [z.declare_subscriber(f"{p}/command", self._on_command)]
            self._alive = z.liveliness().declare_subscriber(f"{p}/alive/daemon", self._on_alive,
                                                           history=True)
            self._start_robot()
            token = z.liveliness().declare_token(f"{p}/alive/robot")
            if self.progress:
                print(f"driver: connected to the Franka at {c.robot_ip}; joint impedance "
                      f"control, state on {p}/state", flush=True)
            self._loop(pub, t0, duration_s)
            self._stop_robot()
        finally:
            if pub is not None:
                last = self._final_record()
                if last is not None:
                    pub.put(last)
            if token is not None:
                token.undeclare()
            z.close()
        return {"counts": self.counts, "wall_s": time.monotonic() - t0, "last_tick": self.tick}

    def _loop(self, pub: Any, t0: float, duration_s: float | None) -> None:
        f = self.franky
        ex = self.ex
        assert ex is not None
        period = self.cfg.period_ms / 1000.0
        next_report = t0 + 2.0
        while not self.stop.is_set() and (duration_s is None
                                          or time.monotonic() - t0 < duration_s):
            self._check_robot()
            now = time.monotonic()
            self._apply_commands(now)
            self._watchdog(now)
            batch = [self.states.popleft() for _ in range(len(self.states))]
            if batch:
                recs = self._records(batch)
                if len(recs):
                    # The reference of the latest tick: the loop tracks it until the next one.
                    self.motion.set_reference(f.JointReference(q=ex.q_ref, dq=ex.qd_ref))
                    pub.put(wire.encode_state(recs))
                    self.counts["states"] += len(recs)
            if self.progress and now >= next_report:
                next_report = now + 2.0
                print(f"driver: robot t={0 if self.tick is None else self.tick / 1e3:7.1f} s  "
                      f"segment {ex.segment} sigma {ex.sigma:.2f} speed {ex.speed:.2f}"
                      f"{'  HOLD' if ex.hold else ''}{' (watchdog)' if ex.watchdog else ''}",
                      flush=True)
            time.sleep(max(0.0, period - (time.monotonic() - now)))

    def _stop_robot(self) -> None:
        """A clean end (a requested duration): ramp the torque loop into damping, then stop."""
        f = self.franky
        try:
            if self.robot.is_in_control:
                self.robot.move(f.TorqueStopMotion(), asynchronous=True)
            self.robot.join_motion(5.0)
        except Exception as exc:  # the stop itself failed: same classification as in the loop
            code = EXIT_REFLEX if _is_reflex(exc) else EXIT_CONNECTION
            raise DriverFault(f"the arm did not stop cleanly ({_line(exc)})", code) from None
