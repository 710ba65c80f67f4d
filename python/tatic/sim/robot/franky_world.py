"""`tatic sim --franky-sim`: franky-sim's FR3 as the arm, with the scenario's simulated person.

In `tatic sim` one process is the arm, its controller and the person. Here the arm is a Franka
FR3 in franky-sim (MuJoCo behind the real libfranka network protocol on a loopback address),
driven by `tatic driver franka` like a real arm, and this process is the world around it: the
arm's physics and the person of the scenario (`tatic.sim.robot.human.ScenarioHuman`, the
benchmark's person of `tatic.sim.person`: the same traits, tables, push state machine, resume
taps). The person sees the robot as anyone in the cell would: its motion as the driver
publishes it (`{prefix}/state`) and the paths the daemon sends it (`{prefix}/command`); this
process never talks to the driver or the daemon otherwise. It publishes the cell's task
(`{prefix}/task`), as a perception system would, until the first segment starts.

A push is an external force on the simulated link (MuJoCo's `xfrc_applied`, at the point of
the link the person's hand is on), seen by the driver only through the measured joint state.
tau_J is reported as an FR3's link-side torque sensors measure it (`link_side_torques`).

Clock: every log row and every person event is stamped with the robot's own clock, the one the
driver publishes (libfranka's `RobotState.time`, the state message id, in ms). When the
scenario is over (or `max_time_s`) it writes `sim.json` and `sim_log.npz` in `tatic sim`'s
format (the demo report reads them), prints `sim: done`, and goes on serving the arm until it
is stopped (SIGINT/SIGTERM): the driver stops the arm, not the world.

Stdout: `READY <ip>` once franky-sim serves (the address to give `tatic driver franka
--robot-ip`), then `person: {json}` at the start and the end of each correction.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from tatic.drivers.fr3 import FR3_Q_MAX, FR3_Q_MIN, FR3_READY_Q, LIMIT_MARGIN
from tatic.errors import TaticError
from tatic.protocol import wire
from tatic.protocol.net import open_session
from tatic.sim.config import load_config as load_generator_config
from tatic.sim.human import Primitive
from tatic.sim.robot.human import ArmGeometry, ScenarioHuman
from tatic.sim.robot.scenario import Scenario
from tatic.sim.robot_files import Segment

Array = NDArray[np.float64]
BODY_PREFIX = "robot0_"  # franky-sim's first (only) robot
LINKS = tuple(f"fr3_link{i}" for i in range(1, 8))
# The control points of the log (`tatic sim`'s, on the FR3's bodies): the TCP, the hand, the
# wrist and the forearm, with the radii of tatic.drivers.fr3.CONTROL_POINTS.
CONTROL_POINTS = (("tcp", 0.02), ("hand", 0.06), ("fr3_link7", 0.05), ("fr3_link6", 0.06),
                  ("fr3_link5", 0.06))
TASK_EVERY = 500  # ticks between task publications until the first segment starts


def _require() -> Any:
    try:
        import franky_sim
    except ImportError:
        raise TaticError("--franky-sim needs franky-sim: pip install 'tatic[franka-sim]'"
                         ) from None
    return franky_sim


# ----------------------------------------------------------------------------- the FR3 body

def fr3_segments() -> dict[str, Segment]:
    """The estimator's contact capsules of the shipped FR3 (models/robots/fr3/fr3.tatic.json),
    as tatic_core reads them."""
    import tatic.models
    import tatic_core as tc

    robot = tc.Robot.from_urdf(str(tatic.models.urdf_path("fr3")),
                               robot_file=str(tatic.models.robot_file_path("fr3")))
    out = {}
    for name in LINKS:
        a, b, r = robot.contact_segment(name)
        out[name] = Segment(np.asarray(a, float), np.asarray(b, float), float(r))
    return out


def capsule(seg: Segment) -> Primitive:
    """A segment as a MuJoCo capsule primitive (link frame: centred, z along a -> b)."""
    ab = seg.b - seg.a
    half = 0.5 * float(np.linalg.norm(ab))
    z = ab / max(2 * half, 1e-12)
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    rot = np.stack([x, np.cross(z, x), z], axis=1)
    return Primitive(int(mujoco.mjtGeom.mjGEOM_CAPSULE), np.array([seg.radius, half, 0.0]),
                     0.5 * (seg.a + seg.b), rot, float(2 * np.pi * seg.radius * 2 * half))


def fr3_geometry(model: mujoco.MjModel) -> ArmGeometry:
    """The person's view of franky-sim's FR3. Its MJCF has meshes only, no primitives, so the
    hand lands on the estimator's capsule of each link (its robot file), on the link frames
    franky-sim and tatic's FR3 share (checked: equal to 1e-15)."""
    segs = fr3_segments()
    body = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY_PREFIX + n)
                     for n in LINKS], dtype=np.int64)
    if (body < 0).any():
        raise TaticError("franky-sim's model has no fr3_link1..7 bodies (another franky-sim?)")
    return ArmGeometry(body, LINKS, segs, [[capsule(segs[n])] for n in LINKS])


def link_side_torques(robot: Any) -> None:
    """Make franky-sim's tau_J what an FR3's link-side torque sensors measure. franky-sim
    reports the torque it applies (the motor side), but its MuJoCo joints carry what sits
    between the motor and a link-side sensor, which that sensor does not see:
    - the motors' reflected inertia (armature, 0.07-0.2 kg m^2), which the arm's own dynamics
      model (and tatic's, from franka_description) does not hold: without it, every joint
      acceleration reads as an external torque of armature x qdd;
    - the joint friction (damping and frictionloss, up to 1.14 N m). Its static part cannot be
      modelled from qd: while a joint sticks (a slow start, a reversal) the torque the
      controller builds up against it, up to the breakaway torque, read as an external
      torque (a phantom Guide at start-up, docs/franka.md). The estimator then models no
      joint friction."""
    from franky_sim.base_simulator import InnerRobotState

    orig = robot._get_state

    def state() -> InnerRobotState:
        st = orig()
        d, m = robot.data, robot.model
        if d is None:
            return st
        dofs = np.asarray(robot._dof_addrs)
        # Friction as MuJoCo applied it in the last step: frictionloss is a constraint force
        # on its own dof (one row per dof, unit Jacobian), damping a passive force.
        rows = np.flatnonzero(d.efc_type[:d.nefc] == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)
        friction = np.zeros(m.nv)
        np.add.at(friction, d.efc_id[rows], d.efc_force[rows])
        friction -= m.dof_damping * d.qvel
        tau = (np.asarray(st.tau_j) - m.dof_armature[dofs] * d.qacc[dofs]
               + friction[dofs])
        return replace(st, tau_j=tuple(float(t) for t in tau))

    robot._get_state = state


def start_pose(robot: Any, p: Array, rest: Array = FR3_READY_Q, iters: int = 1000) -> Array:
    """Joint angles that put the FR3's TCP (franky-sim's O_T_EE) at p with the orientation it
    has at the ready pose: `tatic sim`'s start (the hand hovering over the current component),
    solved as the driver's executor solves its IK (damped least squares, the null space pulled
    to its rest posture, tatic.drivers.executor) and to its fixed point. An arm that starts
    elsewhere in the null space is pulled there by the executor's first ticks, at up to
    `max_joint_step` per tick: an elbow swing the FR3's joint impedance cannot follow
    (docs/franka.md)."""
    rot = np.asarray(robot.kinematics(rest).rotation)
    q = np.asarray(rest, float).copy()
    q[0] = np.arctan2(p[1], p[0])
    lo, hi = FR3_Q_MIN + LIMIT_MARGIN, FR3_Q_MAX - LIMIT_MARGIN

    def pose(q: Array) -> Array:
        t = robot.kinematics(q)
        r = np.asarray(t.rotation)
        e_rot = 0.5 * sum(np.cross(r[:, i], rot[:, i]) for i in range(3))
        return np.concatenate([p - np.asarray(t.translation), e_rot])

    for _ in range(iters):
        e = pose(q)
        jac = np.empty((6, 7))
        for j in range(7):
            dq = np.zeros(7)
            dq[j] = 1e-6
            jac[:, j] = (e - pose(q + dq)) / 1e-6
        pinv = jac.T @ np.linalg.inv(jac @ jac.T + 1e-4 * np.eye(6))
        step = pinv @ e + (np.eye(7) - pinv @ jac) @ (0.2 * (rest - q))
        q = np.clip(q + step, lo, hi)
        if np.linalg.norm(step) < 1e-8:  # the executor's own fixed point (its damping leaves
            break  # ~0.1 mm of task error there, as it does on the arm)
    if np.linalg.norm(pose(q)[:3]) > 1e-3:
        raise TaticError(f"the FR3 cannot reach the start pose {np.round(p, 3).tolist()}")
    return q


# ----------------------------------------------------------------------------- the robot seen

class ObservedArm:
    """The robot's motion as the person sees it, from the protocol alone (tatic.sim.robot.human.
    ArmView): the driver's state records (segment, progress, speed scale, hold, reference) and
    the daemon's path commands (the nominal of each segment as first sent, its updates).
    Zenoh's threads update it; the simulation thread reads it."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.segment = -1
        self.sigma = 1.0
        self.speed = 1.0
        self.hold = False
        self.watchdog = False
        self._moving = False
        self.stamp: float | None = None
        self.x_ref = np.zeros(3)
        self.v_ref = np.zeros(3)
        self.arrivals = 0
        self._arrived: set[int] = set()
        self.first_path: dict[int, Array] = {}
        self.first_sigma: dict[int, Array] = {}
        self.goal_of: dict[int, int] = {}
        self.goal = -1  # the latest path's goal (the person reads an undecided arm from it)
        self.paths: dict[int, tuple[Array, Array]] = {}  # the latest (sigma, p) per segment
        # Every version of every path, stamped with the robot time it was seen at: the log's
        # x_des, goal and keep-out radius are rebuilt from them.
        self.versions: list[tuple[float, int, Array, Array, float]] = []
        self.records: list[NDArray[Any]] = []
        self.commands: list[dict[str, Any]] = []
        self.last_path_stamp = -1.0

    def on_state(self, recs: NDArray[Any]) -> None:
        recs = recs[wire.valid_mask(recs)]
        if not len(recs):
            return
        with self.lock:
            self.records.append(recs.copy())
            done = recs[(recs["segment"] >= 0) & (recs["sigma"] >= 1.0 - 1e-9)]
            for s in np.unique(done["segment"]):
                if int(s) not in self._arrived:
                    self._arrived.add(int(s))
                    self.arrivals += 1
            r = recs[-1]
            self.segment = int(r["segment"])
            self.sigma = float(r["sigma"])
            self.speed = float(r["speed"])
            flags = int(r["flags"])
            self.hold = bool(flags & wire.FLAG_HOLD)
            self.watchdog = bool(flags & wire.FLAG_WATCHDOG)
            self._moving = bool(flags & wire.FLAG_MOVING)
            self.stamp = float(r["stamp"])
            self.x_ref = np.array(r["x_ref"], float)
            self.v_ref = np.array(r["v_ref"], float)

    def on_command(self, msg: dict[str, Any]) -> None:
        kind = msg["kind"]
        if kind == "heartbeat":
            return
        with self.lock:
            t = -1.0 if self.stamp is None else self.stamp
            self.commands.append({"t": t, "kind": kind, "seq": msg["seq"],
                                  **({"segment": msg["segment"], "goal": msg.get("goal")}
                                     if kind == "path" else {}),
                                  **({"scale": msg["scale"]} if kind == "speed" else {}),
                                  **({"explicit": msg.get("explicit") is True}
                                     if kind == "resume" else {})})
            if kind != "path":
                return
            seg = int(msg["segment"])
            self.goal = int(msg.get("goal", -1))
            sig, p = np.asarray(msg["sigma"], float), np.asarray(msg["p"], float)
            if seg not in self.first_path:
                self.first_path[seg], self.first_sigma[seg] = p.copy(), sig.copy()
                self.goal_of[seg] = int(msg.get("goal", -1))
            self.paths[seg] = (sig, p)
            zones = msg.get("keep_out") or []
            self.versions.append((t, seg, sig, p, float(zones[0][1]) if zones else 0.0))
            self.last_path_stamp = t

    def moving(self) -> bool:
        return self._moving

    @property
    def x_des(self) -> Array:
        """Where the executor's path puts the hand now (its latest path at the progress)."""
        path = self.paths.get(self.segment)
        if path is None:
            return self.x_ref.copy()
        sig, p = path
        return np.array([np.interp(self.sigma, sig, p[:, i]) for i in range(3)])


# ----------------------------------------------------------------------------- the world

class FrankyWorld:
    """franky-sim's FR3 and the scenario's person on it, observed over Zenoh (see the module)."""

    def __init__(self, scenario: Scenario, connect: tuple[str, ...] = (),
                 listen: tuple[str, ...] = (), prefix: str = "tatic/arm0", seed: int = 0,
                 out_dir: str | Path | None = None, progress: bool = True,
                 hover_height: float = 0.14) -> None:
        self.franky_sim = _require()
        self.sc = scenario
        self.connect, self.listen = connect, listen
        self.prefix = prefix
        self.seed = seed
        self.out = Path(out_dir) if out_dir else None
        self.progress = progress
        self.hover_height = hover_height
        self.task = scenario.task_message()
        self.view = ObservedArm()
        self.stop = threading.Event()
        self.rows: list[tuple[float, ...]] = []  # robot ms, force, link, control points
        self.human: ScenarioHuman | None = None
        self.geom: ArmGeometry | None = None
        self.server: Any = None
        self._task_json = json.dumps(self.task)
        self._z: Any = None
        self._ticks = 0
        self._acting = False
        self._n_done = 0
        self._idle_since: float | None = None
        self.finished_at: float | None = None
        # The arm touching itself (franky-sim's collision meshes; the two fingers aside):
        # a real FR3 stops on its self-collision reflex there, franky-sim does not, and the
        # lasting contact reads as a push. (first robot time, ticks, the bodies first seen.)
        self.self_contact: dict[str, Any] = {"first_t": None, "ticks": 0, "bodies": None}
        self._arm_bodies = np.zeros(0, np.int64)
        self._finger_bodies = np.zeros(0, np.int64)
        self._next_report = 0.0
        self._t0 = time.monotonic()
        self._t_end: float | None = None
        self.summary: dict[str, Any] = {}

    # ------------------------------------------------------------------ per simulation step
    def robot_ms(self) -> int | None:
        """The robot time (ms) of the state franky-sim sends right after this step: libfranka's
        RobotState.time is the state message's id, which franky-sim keeps per connection."""
        rs = self.server.robot_servers[0] if self.server is not None else None
        if rs is None or not rs.udp_connected:
            return None
        mid = getattr(rs, "_FrankaServer__message_id", None)
        if mid is None:
            raise TaticError("this franky-sim does not keep the state message id where 1.0.x "
                             "does (pin franky-sim>=1.0.4,<1.1)")
        return int(mid)

    def before_step(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        d.xfrc_applied[:] = 0.0
        ms = self.robot_ms()
        h = self.human
        if ms is None or h is None or self.geom is None:
            return
        if not self.rows:  # the driver is connected: the robot's clock runs from here
            self._t0 = time.monotonic()
        t = ms * 1e-3
        v = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, self._hand, v, 0)
        act = h.step(t, d, self.view, float(np.linalg.norm(v[3:])))
        force = np.zeros(3)
        link = -1
        if act is not None:
            body, p, f = act
            # xfrc_applied acts at the body's centre of mass: the force at p is that force
            # and its moment about the centre of mass.
            d.xfrc_applied[body, :3] = f
            d.xfrc_applied[body, 3:] = np.cross(p - d.xipos[body], f)
            force = f
            link = int(np.flatnonzero(self.geom.link_body == body)[0])
        self._check_self_contact(m, d, t)
        pts = d.xpos[self._cp_bodies]
        self.rows.append((float(ms), *force, float(link), *pts.reshape(-1)))
        self._events(h)
        self._ticks += 1
        if self._ticks % TASK_EVERY == 0 and self.view.segment < 0 and self._z is not None:
            self._z.put(f"{self.prefix}/task", self._task_json)
        if self.finished_at is None and self._finished(t):
            # The record ends here; it is written when this process is stopped (writing it
            # now would stall the arm's 1 kHz loop: libfranka times out).
            self.finished_at = t
            self._t_end = time.monotonic()
            print(f"sim: done at robot t={t:.1f} s; corrections {len(h.log)}/"
                  f"{len(self.sc.correction)}; serving the arm until stopped", flush=True)
        if self.progress and t >= self._next_report:
            self._next_report = t + 2.0
            print(f"sim: robot t={t:5.1f} s  corrections done {len(h.log)}/"
                  f"{len(self.sc.correction)}", flush=True)

    def _check_self_contact(self, m: mujoco.MjModel, d: mujoco.MjData, t: float) -> None:
        """Count the ticks on which the last step left two of the arm's bodies in contact."""
        if d.ncon == 0 or not self._arm_bodies.size:
            return
        geoms = np.asarray(d.contact.geom[:d.ncon])
        b = m.geom_bodyid[geoms]
        arm = np.isin(b, self._arm_bodies).all(axis=1)
        fingers = np.isin(b, self._finger_bodies).all(axis=1)
        hit = np.flatnonzero(arm & ~fingers)
        if not hit.size:
            return
        sc = self.self_contact
        sc["ticks"] += 1
        if sc["first_t"] is None:
            sc["first_t"] = t
            sc["bodies"] = [m.body(int(x)).name.removeprefix(BODY_PREFIX) for x in b[hit[0]]]
            print(f"sim: the arm touches itself ({' on '.join(sc['bodies'])}) at robot t="
                  f"{t:.3f} s: a real FR3 would stop on its self-collision reflex here",
                  flush=True)

    def _events(self, h: ScenarioHuman) -> None:
        acting = h.act is not None and h.act.idx >= 0
        if acting and not self._acting:
            assert h.act is not None
            print("person: " + json.dumps({"event": "start", **h.act.log}, default=_json),
                  flush=True)
        self._acting = acting
        while self._n_done < len(h.log):
            print("person: " + json.dumps({"event": "done", **h.log[self._n_done]},
                                          default=_json), flush=True)
            self._n_done += 1

    def _finished(self, t: float) -> bool:
        h = self.human
        assert h is not None
        if t >= self.sc.scenario.max_time_s:
            return True
        v = self.view
        if h.done and not v.moving() and v.arrivals > 0:
            self._idle_since = self._idle_since if self._idle_since is not None else t
            # A path that came while idle (the next segment) restarts the wait.
            if v.last_path_stamp > self._idle_since:
                self._idle_since = t
            return t - self._idle_since >= self.sc.scenario.tail_s
        self._idle_since = None
        return False

    # ------------------------------------------------------------------ run
    def _sim_class(self) -> type:
        from franky_sim.mujoco_simulator import MujocoSimulator

        world = self

        class WorldSimulator(MujocoSimulator):
            def _step(self) -> None:
                world.before_step(self._mj_model, self._mj_data)
                super()._step()

        return WorldSimulator

    def run(self) -> dict[str, Any]:
        fs = self.franky_sim
        from franky_sim.mujoco_simulator import FrankaMujocoRobot
        from franky_sim.simulation_server import LocalHostnames

        comps = np.array([c["position"] for c in self.task["components"]], float)
        start = self.task["current"] if self.task["current"] is not None \
            else self.task["history"][-1]
        q0 = start_pose(FrankaMujocoRobot(), comps[start] + [0.0, 0.0, self.hover_height])
        g = load_generator_config()
        self._t0 = time.monotonic()
        with self._sim_class()() as sim:
            robot = sim.add_robot(initial_q=tuple(float(x) for x in q0))
            link_side_torques(robot)
            with fs.SimulationServer(sim, hostname_candidates=LocalHostnames()) as server:
                m = sim.model
                self.geom = fr3_geometry(m)
                self._hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY,
                                               BODY_PREFIX + "hand")
                names = [m.body(i).name for i in range(m.nbody)]
                self._arm_bodies = np.array([i for i, n in enumerate(names)
                                             if n.startswith(BODY_PREFIX)], np.int64)
                self._finger_bodies = np.array([i for i, n in enumerate(names)
                                                if n.startswith(BODY_PREFIX)
                                                and n.endswith("_finger")], np.int64)
                self._cp_bodies = np.array([mujoco.mj_name2id(
                    m, mujoco.mjtObj.mjOBJ_BODY, BODY_PREFIX + n) for n, _ in
                    CONTROL_POINTS[1:]])
                self.human = ScenarioHuman(self.geom, self.sc, 1e-3, seed=self.seed,
                                           human=g.human)
                z = open_session(self.listen, self.connect)
                try:
                    self._subs = [
                        z.declare_subscriber(f"{self.prefix}/state", self._on_state),
                        z.declare_subscriber(f"{self.prefix}/command", self._on_command)]
                    z.put(f"{self.prefix}/task", self._task_json)
                    self._z = z
                    self.server = server
                    print(f"READY {server.robot_servers[0].hostname}", flush=True)
                    while not self.stop.is_set():
                        server.run_once(True)
                finally:
                    self._z = None
                    z.close()
        self._write()
        return self.summary

    def _on_state(self, sample: Any) -> None:
        try:
            recs = wire.decode_state(sample.payload.to_bytes())
        except Exception:  # not a state message: nothing the person could see
            return
        self.view.on_state(recs)

    def _on_command(self, sample: Any) -> None:
        msg = wire.parse_command(sample.payload.to_bytes())
        if msg is not None:
            self.view.on_command(msg)

    # ------------------------------------------------------------------ the record
    def log(self) -> tuple[Array, list[str]]:
        """`tatic sim`'s 1 kHz log (LOG_COLUMNS), one row per state record the driver published:
        its robot time, progress, speed, flags, measured TCP and reference; the daemon's paths
        at that time (x_des, goal, keep-out radius); the person's force and link and the
        bodies' positions from the simulation at the same robot tick."""
        from tatic.sim.robot.process import LOG_COLUMNS

        v = self.view
        with v.lock:
            recs = np.concatenate(v.records) if v.records else wire.empty_states(0)
            versions = list(v.versions)
            goal_of = dict(v.goal_of)
        _, first = np.unique(recs["seq"], return_index=True)
        recs = recs[first]  # sorted by robot tick, each once
        world = np.asarray(self.rows, float).reshape(-1, 5 + 3 * (len(CONTROL_POINTS) - 1))
        if self.finished_at is not None:
            recs = recs[recs["stamp"] <= self.finished_at + 1e-9]
            world = world[world[:, 0] <= round(1e3 * self.finished_at)]
        n = len(recs)
        t = recs["stamp"].astype(float)
        seg = recs["segment"].astype(int)
        sigma = recs["sigma"].astype(float)
        x_des = np.asarray(recs["x_ref"], float).copy()
        zone = np.zeros(n)
        for s in np.unique(seg[seg >= 0]):
            rows = np.flatnonzero(seg == s)
            vs = [vv for vv in versions if vv[1] == s]
            if not vs:
                continue
            when = np.array([vv[0] for vv in vs])
            which = np.clip(np.searchsorted(when, t[rows], side="right") - 1, 0, None)
            for k in np.unique(which):
                rk = rows[which == k]
                _, _, sg, p, zr = vs[int(k)]
                x_des[rk] = np.stack([np.interp(sigma[rk], sg, p[:, i]) for i in range(3)],
                                     axis=1)
                zone[rk] = zr
        goal = np.array([goal_of.get(int(s), -1) for s in seg], float)
        arrived = np.zeros(n)
        for s in np.unique(seg[seg >= 0]):
            at = np.flatnonzero((seg == s) & (sigma >= 1.0 - 1e-9))
            if at.size:
                arrived[at[0]] += 1
        if len(world):
            k = np.clip(np.searchsorted(world[:, 0], recs["seq"].astype(float)), 0,
                        len(world) - 1)
            w = world[k]
            exact = w[:, 0] == recs["seq"]
            force = np.where(exact[:, None], w[:, 1:4], 0.0)
            link = np.where(exact, w[:, 4], -1.0)
            pts = w[:, 5:]
        else:
            force, link = np.zeros((n, 3)), np.full(n, -1.0)
            pts = np.zeros((n, 3 * (len(CONTROL_POINTS) - 1)))
        flags = recs["flags"].astype(int)
        p_ee = np.asarray(recs["p_ee"], float)
        rows = np.column_stack([
            t, seg, sigma, recs["speed"], (flags & wire.FLAG_HOLD) > 0,
            (flags & wire.FLAG_WATCHDOG) > 0, link, zone, goal, np.cumsum(arrived),
            p_ee, recs["x_ref"], x_des, recs["v_ref"], force, p_ee, pts]).astype(np.float64)
        assert rows.shape[1] == len(LOG_COLUMNS)
        return rows, list(LOG_COLUMNS)

    def _write(self) -> None:
        rows, cols = self.log()
        h = self.human
        assert h is not None
        v = self.view
        ticks = rows[:, 0]
        span = float(ticks[-1] - ticks[0]) if len(ticks) > 1 else 0.0
        # Wall time from the driver's connection to the end of the record.
        wall = (self._t_end or time.monotonic()) - self._t0
        with v.lock:
            commands = list(v.commands)
            first_paths = {str(k): np.round(p, 5).tolist() for k, p in v.first_path.items()}
            first_sigma = {str(k): np.round(s, 6).tolist() for k, s in v.first_sigma.items()}
        self.summary = {
            "robot": "fr3", "arm": "franky-sim",
            "mode": "realtime (franky-sim, tatic driver franka)", "samples": int(len(rows)),
            "sim_time_s": span, "wall_s": wall,
            "realtime_factor": span / max(wall, 1e-9),
            # The share of the robot's ticks the driver published (libfranka keeps only the
            # newest state when two arrive at once).
            "counts": {"commands": len(commands), "state_records": int(len(rows)),
                       "ticks_published": round(len(rows) / max(1e3 * span + 1, 1), 4)},
            "jitter_ms": None, "ignore_commands": False,
            "corrections": h.log, "scenario": self.sc.scenario.name,
            "scripted": [c.operator for c in self.sc.correction],
            "recoveries": h.recoveries, "self_contact": self.self_contact,
            "task": self.task, "commands": commands,
            "first_paths": first_paths, "first_sigma": first_sigma,
            "control_points": [{"name": n, "radius": r} for n, r in CONTROL_POINTS],
        }
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(self.out / "sim_log.npz", rows=rows.astype(np.float32),
                                columns=np.array(cols))
            (self.out / "sim.json").write_text(json.dumps(self.summary, indent=1,
                                                          default=_json))
        if self.progress:
            print(f"sim: wrote {len(rows)} state records over {span:.1f} s of robot time",
                  flush=True)


def _json(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")


def run_world(scenario: Scenario, connect: tuple[str, ...], listen: tuple[str, ...],
              prefix: str, seed: int, out_dir: str | None, progress: bool) -> int:
    world = FrankyWorld(scenario, connect, listen, prefix, seed, out_dir, progress)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: world.stop.set())
    world.run()
    return 0

