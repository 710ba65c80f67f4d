"""End to end without a robot: franky-sim (the FR3 in MuJoCo behind the libfranka protocol),
`tatic driver franka` over real libfranka, and `tatic daemon` on the FR3 model with the rule
engine, as three processes on loopback Zenoh. A push applied in franky-sim's MuJoCo (an
external force on the simulated hand, seen by the driver only through the measured joint
state) is detected and isolated by the daemon; a firm push against the motion is a Stop
that holds the arm; two taps resume it; killing the daemon makes the driver hold (its
watchdog)."""

from __future__ import annotations

import json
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
                    "'tatic[franka-sim]')")
pytest.importorskip("franky_sim", reason="franky-sim is not installed (pip install "
                    "'tatic[franka-sim]')")

HERE = Path(__file__).resolve().parent
PREFIX = "tatic/arm0"


class Watcher:
    """A peer that records the driver's state and the daemon's intent and contact events."""

    def __init__(self, listen: str, connect: str) -> None:
        self.z = open_session(listen=[listen], connect=[connect])
        self.lock = threading.Lock()
        self.recs: list[np.ndarray] = []
        self.intent: list[dict] = []
        self.contact: list[dict] = []
        self.subs = [
            self.z.declare_subscriber(f"{PREFIX}/state", self._state),
            self.z.declare_subscriber(f"{PREFIX}/intent", lambda s: self._json(self.intent, s)),
            self.z.declare_subscriber(f"{PREFIX}/contact",
                                      lambda s: self._json(self.contact, s))]

    def _state(self, sample) -> None:
        rec = wire.decode_state(sample.payload.to_bytes()).copy()
        with self.lock:
            self.recs.append(rec)

    def _json(self, out: list, sample) -> None:
        with self.lock:
            out.append(json.loads(sample.payload.to_bytes()))

    def latest(self) -> np.ndarray:
        with self.lock:
            return self.recs[-1][-1].copy()

    def wait(self, pred, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                got = pred(self)
            if got:
                return got
            time.sleep(0.02)
        raise AssertionError(f"timed out waiting for {what}")

    def close(self) -> None:
        self.z.close()


def _daemon_config(tmp: Path) -> Path:
    from tatic.estimation import ESTIMATOR_CONFIG

    # The shipped (simulated-Panda) estimator values, stated for franky-sim's FR3 (the same
    # kinematics; a real FR3 has its own calibration: docs/real-arms.md), with no joint
    # friction modelled: franky_server.py --pushes reports tau_J link-side, as the FR3's
    # sensors, and a link-side sensor does not see the joint friction. (Before, tau_J carried
    # franky-sim's joint stiction, which no friction model of qd represents: the slow start
    # of the first segment read as a contact, and `threshold` had to be raised to 10.)
    est = ESTIMATOR_CONFIG.read_text().replace('robot = "panda"', 'robot = "fr3"')
    est += ("friction = { viscous = [0, 0, 0, 0, 0, 0, 0], coulomb = [0, 0, 0, 0, 0, 0, 0], "
            "coulomb_velocity = 0.02 }\n")
    assert 'robot = "fr3"' in est
    path = tmp / "cell.toml"
    # stale_ms: this test shares 2 cores with franky-sim and the driver; a real cell keeps
    # the default (50 ms).
    path.write_text('[service]\nrobot_model = "fr3"\nengine = "rule"\nstale_ms = 500.0\n\n'
                    + est)
    return path


def _driver_config(tmp: Path) -> Path:
    # The same load: the daemon's heartbeats (20 Hz) can be late by more than the shipped
    # 150 ms here without anything being wrong; the watchdog itself is tested in
    # test_franka_driver.py and, below, by killing the daemon.
    path = tmp / "driver.toml"
    path.write_text("watchdog_ms = 1000.0\n")
    return path


def _stop(p: subprocess.Popen | None) -> None:
    if p is not None and p.poll() is None:
        p.kill()
        p.wait(10)


def test_a_push_in_franky_sim_is_detected_a_stop_holds_taps_resume_losing_the_daemon_holds(
        tmp_path):
    from tatic.sim.robot.scenario import load_scenario

    task = tmp_path / "task.json"
    task.write_text(json.dumps(load_scenario().task_message()))
    ep_d, ep_w = endpoint(free_port()), endpoint(free_port())
    server = daemon = driver = watcher = None
    try:
        server = subprocess.Popen([sys.executable, str(HERE / "franky_server.py"), "--pushes"],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        first = server.stdout.readline()
        assert first.startswith("READY "), first + server.stderr.read()
        ip = first.split()[1]
        assert ip.startswith("127."), ip  # loopback only
        daemon = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--config",
                                   str(_daemon_config(tmp_path)), "--listen", ep_d,
                                   "--task", str(task)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        watcher = Watcher(ep_w, ep_d)
        driver = subprocess.Popen([sys.executable, "-m", "tatic", "driver", "franka",
                                   "--robot-ip", ip, "--realtime", "ignore",
                                   "--config", str(_driver_config(tmp_path)), "--connect", ep_d,
                                   "--connect", ep_w, "--quiet"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        # The daemon plans the task's first segment and the arm moves along it.
        w = watcher
        w.wait(lambda w: w.recs and np.linalg.norm(w.recs[-1][-1]["v_ref"]) > 0.03, 120.0,
               "the arm moving on the daemon's path")
        # Start-up and the first motion, nobody touching the arm: no contact at all. (The
        # phantom seen here before, at 0.3 s on fr3_link3 and committed as a Guide, was
        # franky-sim's joint stiction in tau_J while the first segment crept: franky_server.)
        def moving_2s(w):
            r = w.recs[-1][-1]
            return (float(r["stamp"]) > 2.0 and np.linalg.norm(r["v_ref"]) > 0.03
                    and not int(r["flags"]) & 3)
        w.wait(moving_2s, 120.0, "2 s of robot time, moving")
        with w.lock:
            assert not w.contact and not w.intent, (w.contact[:3], w.intent[:3])
        n_contact, n_intent = len(w.contact), len(w.intent)
        # A firm push on the hand against the motion: a Stop.
        rec = w.latest()
        v = np.asarray(rec["v_ref"], float)
        f = -25.0 * v / np.linalg.norm(v)
        t_push = float(rec["stamp"])
        server.stdin.write(f"PUSH hand {f[0]:.3f} {f[1]:.3f} {f[2]:.3f} 0.8\n")
        server.stdin.flush()
        assert server.stdout.readline().startswith("PUSHED")
        w.wait(lambda w: any(e["phase"] == "commit" for e in w.intent[n_intent:]), 60.0,
               "a decision")
        commit = next(e for e in w.intent[n_intent:] if e["phase"] == "commit")
        links = [c["link"] for c in w.contact[n_contact:] if c["link"] is not None]
        print(f"\ncommit {commit['operator']} at +{commit['stamp'] - t_push:.3f} s robot time; "
              f"isolated {sorted(set(links), key=links.count)[::-1]}")
        assert links and max(set(links), key=links.count) == "fr3_link7", links
        assert commit["contact"]["link"] == "fr3_link7"
        assert commit["operator"] == "stop", commit
        held = w.wait(lambda w: int(w.recs[-1][-1]["flags"]) & wire.FLAG_HOLD
                      and w.recs[-1][-1], 30.0, "the driver's hold")
        t_hold = float(held["stamp"])
        w.wait(lambda w: float(w.recs[-1][-1]["stamp"]) > t_hold + 1.0, 60.0, "1 s of hold")
        with w.lock:
            recs = np.concatenate(w.recs)
        after = recs[recs["stamp"] > t_hold + 0.5]
        assert (after["flags"] & wire.FLAG_HOLD).all()
        assert float(np.ptp(after["sigma"])) < 1e-6  # the reference stands still
        # Two taps on the hand (0.1 s each) end the Stop's hold: the daemon's explicit resume.
        # They count once the Stop push has been released and the arm quiet for arm_after_s
        # (0.3 s): tap after the release event and 0.6 s of robot time.
        rel = w.wait(lambda w: next((e for e in w.intent[n_intent:]
                                     if e["phase"] == "release"), None), 60.0,
                     "the Stop push's release")
        w.wait(lambda w: float(w.recs[-1][-1]["stamp"]) > rel["stamp"] + 0.6, 60.0,
               "0.6 s after the release")
        n_intent = len(w.intent)
        for _ in range(2):
            server.stdin.write("PUSH hand 0 0 -20 0.1\n")
            server.stdin.flush()
            assert server.stdout.readline().startswith("PUSHED")
            time.sleep(0.4)
        w.wait(lambda w: any(e["phase"] == "resume" for e in w.intent[n_intent:]), 60.0,
               "the taps' resume")
        moving = w.wait(lambda w: not int(w.recs[-1][-1]["flags"]) & wire.FLAG_HOLD
                        and w.recs[-1][-1], 30.0, "the hold lifted")
        w.wait(lambda w: float(w.recs[-1][-1]["sigma"]) > float(moving["sigma"]) + 0.01
               or int(w.recs[-1][-1]["segment"]) != int(moving["segment"]), 60.0,
               "progress on the path after the taps")
        # Losing the daemon: the driver's watchdog holds, latched.
        daemon.kill()
        daemon.wait(10)
        w.wait(lambda w: int(w.recs[-1][-1]["flags"]) & wire.FLAG_WATCHDOG, 30.0,
               "the driver's watchdog")
        assert driver.poll() is None  # it holds; it does not exit
    finally:
        if watcher is not None:
            watcher.close()
            with watcher.lock:
                n = sum(len(r) for r in watcher.recs)
                last = watcher.recs[-1][-1] if watcher.recs else None
            for c in watcher.contact[::4]:
                print("contact", round(c["stamp"], 3), c["link"], np.round(c["force"], 1))
            for e in watcher.intent[:12]:
                print("intent", round(e["stamp"], 3), e["phase"], e["operator"])
            print(f"\nwatcher: {n} state records, last flags "
                  f"{None if last is None else int(last['flags'])}, "
                  f"{len(watcher.intent)} intent, {len(watcher.contact)} contact events")
        for name, p in (("driver", driver), ("daemon", daemon), ("server", server)):
            _stop(p)
            if p is not None and p.stderr is not None:
                print(f"{name} stderr: {p.stderr.read()[-2000:]}")
