"""`tatic driver franka` end to end: the driver connects to franky-sim (the FR3 in MuJoCo behind
the real libfranka network protocol, on a loopback address) with the real client library, and
this test talks to it over real Zenoh on 127.0.0.1 exactly as the daemon does (tatic.command/1
out, tatic.state/1 in, the daemon's liveliness token, heartbeats at 20 Hz).

Every check is on the robot's own clock or on the measured TCP pose, so a slow machine makes
the test slower, never wrong. Skipped only when the `franka` extra is not installed.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tatic.protocol import wire
from tatic.protocol.net import endpoint, free_port, open_session

pytest.importorskip("franky", reason="the franka extra is not installed (pip install "
                    "'tatic[franka]')")

PREFIX = "tatic/arm0"
HERE = Path(__file__).resolve().parent


class Daemonside:
    """The daemon's side of the wire: commands + heartbeats out, state records in."""

    def __init__(self, ep: str) -> None:
        self.z = open_session(listen=[ep])
        self.pub = self.z.declare_publisher(f"{PREFIX}/command")
        self.token = self.z.liveliness().declare_token(f"{PREFIX}/alive/daemon")
        self.lock = threading.Lock()
        self.recs: list[np.ndarray] = []
        self.arrival: list[float] = []
        self.seq = 0
        self.last_sent = 0.0
        self.beating = threading.Event()
        self.closed = threading.Event()
        self.sub = self.z.declare_subscriber(f"{PREFIX}/state", self._on_state)
        self.hb = threading.Thread(target=self._heartbeats, daemon=True)
        self.hb.start()

    def _on_state(self, sample) -> None:
        rec = wire.decode_state(sample.payload.to_bytes()).copy()
        with self.lock:
            self.recs.append(rec)
            self.arrival.append(time.monotonic())

    def send(self, kind: str, **body) -> None:
        msg = wire.command(kind, self.seq, time.monotonic(), "arm0", **body)
        self.seq += 1
        self.pub.put(wire.dumps(msg))
        self.last_sent = time.monotonic()

    def _heartbeats(self) -> None:
        while not self.closed.is_set():
            if self.beating.is_set():
                self.send("heartbeat")
            time.sleep(0.02)  # 50 Hz (the daemon: 20 Hz): margin on a loaded test machine

    def records(self) -> np.ndarray:
        with self.lock:
            return np.concatenate(self.recs) if self.recs else wire.empty_states(0)

    def latest(self) -> np.ndarray:
        with self.lock:
            return self.recs[-1][-1].copy()

    def wait(self, pred, timeout: float, what: str) -> np.ndarray:
        """The first new record that satisfies pred (wall-clock timeout: the sim may be slow)."""
        with self.lock:
            start = len(self.recs)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                new = self.recs[start:]
                start = len(self.recs)
            for chunk in new:
                hit = np.flatnonzero([pred(r) for r in chunk])
                if hit.size:
                    return chunk[hit[0]].copy()
            time.sleep(0.01)
        raise AssertionError(f"timed out waiting for {what}")

    def wait_robot_time(self, dt: float, timeout: float = 60.0) -> np.ndarray:
        t_end = float(self.latest()["stamp"]) + dt
        return self.wait(lambda r: r["stamp"] >= t_end, timeout, f"{dt} s of robot time")

    def close(self) -> None:
        self.closed.set()
        self.hb.join(1.0)
        self.z.close()


def finish(side: Daemonside, segment: int, timeout: float = 90.0) -> int:
    """Run `segment` to its end. On a heavily loaded machine a heartbeat can arrive late enough
    for the driver's watchdog to latch a hold (correctly); resume it then, and say how often."""
    deadline = time.monotonic() + timeout
    extra = 0
    while time.monotonic() < deadline:
        r = side.latest()
        if r["segment"] == segment and r["sigma"] >= 1.0:
            if extra:
                print(f"segment {segment}: {extra} watchdog hold(s) from load, resumed")
            return extra
        if int(r["flags"]) & wire.FLAG_WATCHDOG:
            extra += 1
            side.send("resume", explicit=True)  # the operator's resume
            time.sleep(0.3)
        time.sleep(0.02)
    raise AssertionError(f"segment {segment} did not finish")


def line_path(p0: np.ndarray, p1: np.ndarray, quat: np.ndarray, duration: float,
              segment: int) -> dict:
    sig = np.linspace(0.0, 1.0, 21)
    return {"segment": segment, "goal": segment, "sigma": sig, "t": sig * duration,
            "p": p0[None, :] + sig[:, None] * (p1 - p0)[None, :], "quat": quat}


def tcp_speed(recs: np.ndarray) -> np.ndarray:
    """Measured TCP speed from p_ee over the robot's clock, over 10 ms steps."""
    p, t = recs["p_ee"], recs["stamp"]
    k = 10
    return np.linalg.norm(p[k:] - p[:-k], axis=1) / np.maximum(t[k:] - t[:-k], 1e-6)


def assert_held_since(side: Daemonside, t_h: float) -> np.ndarray:
    """After a hold at robot time t_h: the reference is at rest once the 50 ms ramp is over,
    and the measured arm comes to rest with it (the impedance loop settles in ~0.5 s)."""
    recs = side.records()
    after = recs[recs["stamp"] >= t_h]
    ref_rest = after[after["stamp"] >= t_h + 0.1]
    assert np.all(ref_rest["speed"] == 0.0)
    assert np.ptp(ref_rest["sigma"]) == 0.0
    assert np.linalg.norm(ref_rest["v_ref"], axis=1).max() < 1e-6
    arm_rest = after[after["stamp"] >= t_h + 0.5]
    assert arm_rest.size > 100 and tcp_speed(arm_rest).max() < 0.005
    # Travel after the hold: the ramp at 0.056 m/s and the loop's tracking lag.
    assert np.linalg.norm(after["p_ee"][-1] - after["p_ee"][0]) < 0.015
    assert np.all(after["flags"] & wire.FLAG_MOVING)  # stopped mid-segment, not arrived
    return after


def start_driver(ip: str, ep: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "tatic", "driver", "franka", "--robot-ip", ip,
                             "--realtime", "ignore", "--connect", ep, "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def rig():
    pytest.importorskip("franky_sim", reason="franky-sim is not installed (pip install "
                        "'tatic[franka-sim]')")
    server = subprocess.Popen([sys.executable, str(HERE / "franky_server.py")],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    driver = side = None
    try:
        first = server.stdout.readline()
        assert first.startswith("READY "), first + server.stderr.read()
        ip = first.split()[1]
        assert ip.startswith("127."), ip  # loopback only
        ep = endpoint(free_port())
        side = Daemonside(ep)
        driver = start_driver(ip, ep)
        side.wait(lambda r: True, 60.0, "the first state record")
        box = {"side": side, "driver": driver, "server": server, "ip": ip, "ep": ep}
        yield box
        driver = box["driver"]
    finally:
        for p in (driver, server):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(10)
        if side is not None:
            side.close()


def test_state_flows_on_the_robots_clock(rig):
    side = rig["side"]
    side.wait_robot_time(1.0)
    recs = side.records()
    assert np.all(wire.valid_mask(recs))
    seq, stamp = recs["seq"].astype(np.int64), recs["stamp"]
    assert np.all(np.diff(seq) > 0) and np.all(np.diff(stamp) > 0)
    np.testing.assert_allclose(stamp, seq * 1e-3)  # the robot's 1 ms tick is seq
    # Nearly every robot tick arrives: ~1 kHz on the robot's clock.
    covered = seq.size / (seq[-1] - seq[0] + 1)
    print(f"state: {seq.size} records over {seq[-1] - seq[0] + 1} robot ticks ({covered:.1%})")
    assert covered > 0.9, covered
    last = recs[-1]
    # At rest the measured joint torques hold the arm against gravity (FR3: joints 2 and 4).
    assert abs(last["tau"][1]) > 5.0 and abs(last["tau"][3]) > 5.0
    assert np.linalg.norm(last["qd"]) < 0.05
    assert 0.3 < last["p_ee"][0] < 0.8 and 0.2 < last["p_ee"][2] < 0.8
    np.testing.assert_allclose(np.linalg.norm(last["quat_ee"]), 1.0, atol=1e-9)
    assert int(last["flags"]) & wire.FLAG_MOVING == 0 and last["segment"] == -1
    # The executor's kinematics (the robot's own model) put the TCP where the robot's
    # measured O_T_EE does: x_ref = fk(q_ref = q at start) against p_ee now.
    assert np.linalg.norm(last["x_ref"] - last["p_ee"]) < 1e-3


def test_a_path_moves_the_arm(rig):
    side = rig["side"]
    side.beating.set()
    r0 = side.latest()
    p0, quat = r0["p_ee"].copy(), r0["quat_ee"].copy()
    p1 = p0 + np.array([0.0, 0.10, -0.05])
    side.send("path", **line_path(p0, p1, quat, 2.0, 0))
    finish(side, 0)
    side.wait_robot_time(0.5)  # settle
    end = side.latest()
    assert np.linalg.norm(end["p_ee"] - p1) < 0.01, end["p_ee"] - p1  # measured, 1 cm
    assert np.linalg.norm(end["x_ref"] - p1) < 0.002
    rig["p0"], rig["p1"], rig["quat"] = p0, p1, quat


def test_hold_stops_the_arm_and_resume_continues(rig):
    side = rig["side"]
    side.send("path", **line_path(rig["p1"], rig["p0"], rig["quat"], 2.0, 1))
    side.wait(lambda r: r["segment"] == 1 and r["sigma"] >= 0.3, 60.0, "segment 1 at 0.3")
    side.send("hold")
    held = side.wait(lambda r: int(r["flags"]) & wire.FLAG_HOLD, 10.0, "the hold flag")
    side.wait_robot_time(1.0)
    assert_held_since(side, float(held["stamp"]))
    frozen = float(side.latest()["sigma"])
    side.send("resume")
    side.wait(lambda r: r["sigma"] > frozen + 0.01, 30.0, "progress after resume")
    finish(side, 1)


def test_watchdog_holds_and_only_resume_releases_it(rig):
    side = rig["side"]
    side.send("path", **line_path(rig["p0"], rig["p1"], rig["quat"], 2.0, 2))
    side.wait(lambda r: r["segment"] == 2 and r["sigma"] >= 0.3, 60.0, "segment 2 at 0.3")
    side.beating.clear()  # the daemon goes silent
    time.sleep(0.06)  # a heartbeat already on its way
    silent_since = side.last_sent
    hit = side.wait(lambda r: int(r["flags"]) & wire.FLAG_WATCHDOG, 10.0, "the watchdog")
    with side.lock:
        latency = side.arrival[-1] - silent_since
    print(f"watchdog: hold flag seen {1e3 * latency:.0f} ms after the last command (wall)")
    assert latency < 1.0  # configured 150 ms; generous for a loaded CI machine
    assert int(hit["flags"]) & wire.FLAG_HOLD  # latched as a hold
    side.beating.set()  # commands are fresh again: still held until an explicit resume
    side.wait_robot_time(1.0)
    # The daemon's own automatic resume (after its stale hold) is not explicit: still held.
    side.send("resume")
    side.wait_robot_time(0.5)
    after = assert_held_since(side, float(hit["stamp"]))
    assert np.all(after["flags"] & wire.FLAG_WATCHDOG)
    frozen = float(side.latest()["sigma"])
    side.send("resume", explicit=True)  # a person's tap gesture, as the daemon reads it
    side.wait(lambda r: r["sigma"] > frozen + 0.01, 30.0, "progress after resume")
    finish(side, 2)


def test_losing_the_daemons_token_holds(rig):
    side = rig["side"]
    side.send("path", **line_path(rig["p1"], rig["p0"], rig["quat"], 2.0, 3))
    side.wait(lambda r: r["segment"] == 3 and r["sigma"] >= 0.3, 60.0, "segment 3 at 0.3")
    side.token.undeclare()  # the daemon died; heartbeats from a stale peer would not help
    side.wait(lambda r: int(r["flags"]) & wire.FLAG_WATCHDOG, 10.0, "the watchdog")
    side.token = side.z.liveliness().declare_token(f"{PREFIX}/alive/daemon")
    time.sleep(0.3)
    frozen = float(side.latest()["sigma"])
    side.send("resume", explicit=True)
    side.wait(lambda r: r["sigma"] > frozen + 0.01, 30.0, "progress after resume")
    finish(side, 3)


def test_speed_scales_progress_on_the_robots_clock(rig):
    side = rig["side"]
    side.send("path", **line_path(rig["p0"], rig["p1"], rig["quat"], 4.0, 4))
    side.wait(lambda r: r["segment"] == 4 and r["sigma"] >= 0.1, 60.0, "segment 4 at 0.1")
    side.send("speed", scale=0.5)
    slow = side.wait(lambda r: r["segment"] == 4 and r["speed"] == 0.5, 10.0, "speed 0.5")
    side.wait_robot_time(0.5)
    recs = side.records()
    win = recs[(recs["stamp"] >= float(slow["stamp"])) & (recs["segment"] == 4)]
    rate = np.polyfit(win["stamp"], win["sigma"], 1)[0]
    assert abs(rate - 0.5 / 4.0) < 0.01, rate  # half of the nominal 1/4 per second
    assert np.all(win["speed"] == 0.5)
    side.send("speed", scale=1.0)
    finish(side, 4)


def test_sigterm_brings_the_arm_to_rest_and_exits_cleanly(rig):
    side = rig["side"]
    rig["driver"].terminate()
    assert rig["driver"].wait(timeout=30) == 0, rig["driver"].stderr.read()
    time.sleep(0.2)
    last = side.latest()
    assert int(last["flags"]) & (wire.FLAG_HOLD | wire.FLAG_WATCHDOG) == 3
    # A new driver takes the same arm over (franky-sim accepts the next client).
    rig["driver"] = start_driver(rig["ip"], rig["ep"])
    side.wait(lambda r: r["stamp"] > 0 and int(r["flags"]) == 0, 60.0, "the new driver's state")


def test_a_lost_connection_stops_the_driver_with_one_clear_error(rig):
    side, driver, server = rig["side"], rig["driver"], rig["server"]
    server.kill()
    rc = driver.wait(timeout=30)
    err = driver.stderr.read().strip().splitlines()
    assert rc == 4, err
    assert len(err) == 1 and err[0].startswith("tatic driver franka: error: lost the arm"), err
    time.sleep(0.2)
    last = side.latest()
    assert int(last["flags"]) & (wire.FLAG_HOLD | wire.FLAG_WATCHDOG) == 3
    assert int(last["flags"]) & wire.FLAG_MOVING == 0


def test_no_robot_is_one_clear_error_within_seconds():
    ep = endpoint(free_port())
    t0 = time.monotonic()
    # 127.0.0.254: loopback, nothing listens on libfranka's port there.
    out = subprocess.run([sys.executable, "-m", "tatic", "driver", "franka", "--robot-ip",
                          "127.0.0.254", "--realtime", "ignore", "--connect", ep, "--quiet"],
                         capture_output=True, text=True, timeout=60)
    wall = time.monotonic() - t0
    err = out.stderr.strip().splitlines()
    assert out.returncode == 4, out.stderr
    assert len(err) == 1 and "no Franka robot" in err[0], err
    assert wall < 30  # connect_timeout_s = 5 plus the interpreter's start


def test_shipped_config_holds_within_200_ms():
    from tatic.drivers.cli import load_franka_config

    cfg = load_franka_config(None, {"robot_ip": "127.0.0.1"})
    assert cfg.watchdog_ms + 1e3 * cfg.executor.stop_ramp_s <= 200.0
    assert len(cfg.collision.upper_torque) == 7


def _push_loads(poses: list[np.ndarray], force: float, seed: int = 0):
    """Worst joint torques, and worst EE wrench as libfranka estimates it (pinv(J_EE^T) tau),
    of a push of `force` N at points on the FR3's surface (links 1-7 and the hand, 7 cm off
    the line between joint origins), in every direction, over the given poses (Pinocchio on
    franky-sim's FR3 description)."""
    pin = pytest.importorskip("pinocchio")
    franky_sim = pytest.importorskip("franky_sim", reason="franky-sim is not installed")
    urdf = Path(franky_sim.__file__).parent / "assets" / "fr3_clean.urdf"
    m = pin.buildModelFromUrdf(str(urdf))
    l8 = m.getFrameId("link8")
    fr = m.frames[l8]
    tcp = m.addFrame(pin.Frame("tcp", fr.parentJoint, l8,
                               fr.placement * pin.SE3(np.eye(3), np.array([0, 0, 0.1034])),
                               pin.FrameType.OP_FRAME))
    d = m.createData()
    rng = np.random.default_rng(seed)
    worst_tau, worst_w = np.zeros(7), np.zeros(6)
    for q in poses:
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        jee_pinv = np.linalg.pinv(pin.getFrameJacobian(m, d, tcp, pin.LOCAL_WORLD_ALIGNED).T)
        for jid in range(1, 8):
            jj = pin.getJointJacobian(m, d, jid, pin.LOCAL_WORLD_ALIGNED)
            o = d.oMi[jid].translation
            nxt = d.oMi[jid + 1].translation if jid < 7 else d.oMf[tcp].translation
            for s in np.linspace(0.0, 1.0, 5):
                off = rng.normal(size=(4, 3))
                pts = o + s * (nxt - o) + 0.07 * off / np.linalg.norm(off, axis=1)[:, None]
                for p in pts:
                    jp = jj[:3] - pin.skew(p - o) @ jj[3:]  # the point's linear Jacobian
                    worst_tau = np.maximum(worst_tau, force * np.linalg.norm(jp, axis=0))
                    f = rng.normal(size=(4, 3))
                    f *= force / np.linalg.norm(f, axis=1)[:, None]
                    worst_w = np.maximum(worst_w, np.abs(jee_pinv @ (jp.T @ f.T)).max(axis=1))
    return worst_tau, worst_w


def test_a_30_newton_push_stays_under_the_reflex_thresholds():
    from tatic.drivers.cli import load_franka_config
    from tatic.drivers.fr3 import FR3_Q_MAX, FR3_Q_MIN, FR3_READY_Q

    col = load_franka_config(None, {"robot_ip": "127.0.0.1"}).collision
    rng = np.random.default_rng(1)
    anywhere = [FR3_READY_Q] + [rng.uniform(FR3_Q_MIN, FR3_Q_MAX) for _ in range(60)]
    tau, _ = _push_loads(anywhere, 30.0)
    # Joint torques: over the whole joint range, with a margin for model error in motion.
    assert np.all(1.3 * tau <= np.asarray(col.upper_torque)), (tau, col.upper_torque)
    # The EE wrench estimate blows up near singular poses; bound it over the working poses
    # around the ready pose (+-0.6 rad), where the cell's paths run.
    work = [np.clip(FR3_READY_Q + rng.uniform(-0.6, 0.6, 7), FR3_Q_MIN, FR3_Q_MAX)
            for _ in range(60)]
    _, w = _push_loads([FR3_READY_Q] + work, 30.0)
    assert np.all(1.3 * w <= np.asarray(col.upper_force)), (w, col.upper_force)
    print(f"30 N push: worst joint torques {np.round(tau, 1)} N m; worst EE wrench estimate "
          f"in working poses {np.round(w, 1)}")


def test_after_a_stall_the_reference_does_not_jump_ahead():
    """A backlog of 300 robot ticks (this process stalled 0.3 s while the arm ran on) reaches
    the executor in one wake-up: it advances at most max_catchup_ms (50 ms) of path, so the
    reference sent to the arm moves on smoothly instead of jumping 0.3 s ahead. The real
    driver code and the real executor (on the simulated Panda's kinematics)."""
    from tatic.drivers.franka import FrankaConfig, FrankaDriver
    from tatic.sim.config import load_config
    from tatic.sim.robot.executor import Executor, ExecutorConfig
    from tatic.sim.scene import READY_Q, build_scene

    drv = FrankaDriver(FrankaConfig(robot_ip="127.0.0.1"), progress=False)
    drv.ex = ex = Executor(build_scene(load_config()), READY_Q, 1e-3, ExecutorConfig())
    p0 = ex.x_ref.copy()
    ex.set_path(line_path(p0, p0 + np.array([0.0, 0.1, 0.0]), np.array([0.0, 1.0, 0.0, 0.0]),
                          2.0, 0))
    t_ee = np.eye(4)

    def batch(ticks):
        return [(k, READY_Q, np.zeros(7), np.zeros(7), t_ee) for k in ticks]

    drv._records(batch(range(1000, 1010)))  # steady: one executor tick per robot tick
    tau0 = ex.tau
    recs = drv._records(batch(range(1010, 1310)))  # the burst after a 0.3 s stall
    assert len(recs) == 300 and np.all(np.diff(recs["seq"].astype(np.int64)) == 1)
    np.testing.assert_allclose(ex.tau - tau0, 0.050, atol=1e-9)  # 50 ms of path, not 300
    assert drv.counts["stalled_ticks"] == 250
    assert np.all(recs["sigma"][50:] == recs["sigma"][49])  # the reference waits, then goes on
    drv._records(batch(range(1310, 1320)))
    np.testing.assert_allclose(ex.tau - tau0, 0.060, atol=1e-9)


def test_the_watchdog_latch_ends_only_on_an_explicit_resume():
    """The real driver's command and watchdog logic, on the real executor (the simulated
    Panda's kinematics), its clock driven by the test. After a watchdog hold, fresh commands
    and the daemon's automatic `resume` (not explicit) leave the arm held at a standstill;
    only `resume` with `explicit: true` releases it. A plain hold/resume without a watchdog
    hold works as before."""
    from tatic.drivers.franka import FrankaConfig, FrankaDriver
    from tatic.sim.config import load_config
    from tatic.sim.robot.executor import Executor, ExecutorConfig
    from tatic.sim.scene import READY_Q, build_scene

    drv = FrankaDriver(FrankaConfig(robot_ip="127.0.0.1"), progress=False)
    drv.ex = ex = Executor(build_scene(load_config()), READY_Q, 1e-3, ExecutorConfig())
    t_ee = np.eye(4)
    seq = iter(range(10**6))
    tick = iter(range(1000, 10**6))

    def receive(now: float, kind: str, **body) -> None:
        # what _on_command does with a sample, at a test-chosen wall time
        msg = wire.parse_command(wire.dumps(wire.command(kind, next(seq), now, "arm0", **body)))
        assert msg is not None
        drv.last_cmd_wall = now
        if kind != "heartbeat":
            drv.cmds.append(msg)

    def run(now: float, ms: int) -> np.ndarray:
        """`ms` robot ticks at wall time `now`, heartbeats keeping the link fresh."""
        receive(now, "heartbeat")
        drv._apply_commands(now)
        drv._watchdog(now)
        return drv._records([(next(tick), READY_Q, np.zeros(7), np.zeros(7), t_ee)
                             for _ in range(ms)])

    drv.daemon_alive = True
    p0 = ex.x_ref.copy()
    receive(0.0, "path", **line_path(p0, p0 + np.array([0.0, 0.1, 0.0]),
                                     np.array([0.0, 1.0, 0.0, 0.0]), 2.0, 0))
    assert run(0.0, 300)["sigma"][-1] > 0.0

    # A plain hold and plain resume (no watchdog hold): the resume releases it.
    receive(0.3, "hold")
    held = run(0.3, 100)
    assert held["speed"][-1] == 0.0
    receive(0.4, "resume")
    assert run(0.4, 300)["speed"][-1] > 0.0

    # Silence beyond watchdog_ms: the watchdog latches a hold.
    drv._watchdog(0.4 + 0.2)
    assert ex.watchdog and ex.hold and drv.counts["watchdog_holds"] == 1
    recs = run(0.6, 100)
    assert np.all(recs["flags"] & wire.FLAG_WATCHDOG) and recs["speed"][-1] == 0.0

    # Commands return, then the daemon's own (not explicit) resume: the latch stays.
    frozen = float(recs["sigma"][-1])
    receive(0.7, "resume")
    recs = run(0.7, 500)
    assert np.all(recs["flags"] & wire.FLAG_WATCHDOG) and np.all(recs["flags"] & wire.FLAG_HOLD)
    assert np.all(recs["speed"] == 0.0) and np.all(recs["sigma"] == frozen)
    assert drv.counts["resume_not_explicit"] == 1

    # An explicit resume while the link is down is refused too (the daemon is gone).
    drv.daemon_alive = False
    receive(1.2, "resume", explicit=True)
    recs = run(1.2, 100)
    assert np.all(recs["flags"] & wire.FLAG_WATCHDOG) and drv.counts["resume_refused"] == 1
    drv.daemon_alive = True

    # The person's gesture (or an operator's command): the explicit resume releases it.
    receive(1.3, "resume", explicit=True)
    recs = run(1.3, 300)
    assert not np.any(recs["flags"] & (wire.FLAG_WATCHDOG | wire.FLAG_HOLD))
    assert recs["speed"][-1] > 0.0 and recs["sigma"][-1] > frozen


def test_the_arms_reflex_stops_the_driver_for_good():
    """The arm's own reflex (franky-sim fires it on SIGUSR1 as an FR3 does: the motion aborted
    with libfranka's reflex status, the state in reflex mode with `joint_reflex` set): the
    driver stops with exit 3 and one line, its last state record says held, not moving; a
    new driver refuses the arm while it reports the error (a person must clear it)."""
    pytest.importorskip("franky_sim", reason="franky-sim is not installed")
    server = subprocess.Popen([sys.executable, str(HERE / "franky_server.py")],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    side = driver = None
    try:
        first = server.stdout.readline()
        assert first.startswith("READY "), first + server.stderr.read()
        ip = first.split()[1]
        assert ip.startswith("127."), ip  # loopback only
        ep = endpoint(free_port())
        side = Daemonside(ep)
        driver = start_driver(ip, ep)
        side.wait(lambda r: True, 60.0, "the first state record")
        side.wait_robot_time(0.3)
        server.send_signal(signal.SIGUSR1)
        assert server.stdout.readline().strip() == "REFLEX"
        rc = driver.wait(timeout=30)
        err = driver.stderr.read().strip().splitlines()
        assert rc == 3, err
        assert len(err) == 1 and "stopped on its own reflex" in err[0], err
        assert "joint_reflex" in err[0] and "not restarting" in err[0], err
        time.sleep(0.2)
        last = side.latest()
        assert int(last["flags"]) & (wire.FLAG_HOLD | wire.FLAG_WATCHDOG) == 3
        assert int(last["flags"]) & wire.FLAG_MOVING == 0
        # The error stays until a person clears it: a new driver will not take the arm.
        again = subprocess.run([sys.executable, "-m", "tatic", "driver", "franka",
                                "--robot-ip", ip, "--realtime", "ignore", "--connect", ep,
                                "--quiet"], capture_output=True, text=True, timeout=60)
        err = again.stderr.strip().splitlines()
        assert again.returncode == 3, again.stderr
        assert len(err) == 1 and "the arm reports errors" in err[0], err
    finally:
        for p in (driver, server):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(10)
        if side is not None:
            side.close()


def test_bad_commands_are_counted_logged_rate_limited_and_never_raise():
    """The driver's Zenoh command callback (the same defensive path as tatic sim's): garbage,
    a sample whose payload cannot be read and a valid command after them. Nothing raises in
    Zenoh's thread, each bad one is counted, one log line covers the burst, and the valid
    command still queues."""
    import io
    from collections import deque

    from tatic.daemon.guard import DropLog
    from tatic.drivers.franka import FrankaDriver

    class Sample:
        def __init__(self, raw):
            self.raw = raw

        @property
        def payload(self):
            if self.raw is None:
                raise RuntimeError("no payload")
            return self

        def to_bytes(self):
            return self.raw

    log = io.StringIO()
    drv = FrankaDriver.__new__(FrankaDriver)  # its command callback only: no arm needed
    drv.counts = {"rejected": 0}
    drv.cmds = deque()
    drv.last_cmd_wall = None
    drv.drops = DropLog("tatic driver franka", stream=log)
    for raw in (b"\xff\x00garbage", b"{}", b'{"schema": "tatic.command/1", "kind": "path"}', None):
        drv._on_command(Sample(raw))
    assert drv.counts["rejected"] == 4 and not drv.cmds and drv.last_cmd_wall is None
    assert drv.drops.lines == 1 and "dropped a bad command" in log.getvalue()
    good = {"schema": wire.COMMAND_SCHEMA, "kind": "hold", "reason": "test", "seq": 0, "stamp": 0.0}
    import json
    drv._on_command(Sample(json.dumps(good).encode()))
    assert len(drv.cmds) == 1 and drv.cmds[0]["kind"] == "hold"
