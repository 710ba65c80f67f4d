"""Lockstep `tatic sim`: a state block lost on the way is published again, so one lost
message does not stall the whole run until the ack timeout (seen on a loaded 2-core machine:
"the daemon stopped answering" after the daemon had processed every block it received)."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

from tatic.protocol.net import endpoint, free_port, open_session
from tatic.sim.robot import process


def test_a_lost_block_is_sent_again_and_acknowledged() -> None:
    port = free_port()
    robot = open_session(listen=[endpoint(port)])
    daemon = open_session(connect=[endpoint(port)])
    # The waiting side, exactly the sim's: its ack condition and counters.
    sim = SimpleNamespace(cfg=SimpleNamespace(ack_timeout_s=10.0), ack_cv=threading.Condition(),
                          ack=-1, counts={"state_resends": 0})
    got: list[bytes] = []

    def on_state(sample: object) -> None:
        got.append(sample.payload.to_bytes())  # type: ignore[attr-defined]
        if len(got) >= 2:  # the first copy is "lost": only a second one is answered
            with sim.ack_cv:
                sim.ack = 7
                sim.ack_cv.notify_all()

    try:
        sub = daemon.declare_subscriber("t/state", on_state)
        pub = robot.declare_publisher("t/state")
        time.sleep(0.5)  # the sessions see each other
        pub.put(b"block-7")
        t0 = time.monotonic()
        ok = process.RobotProcess._wait_ack(sim, 7, pub, b"block-7")  # type: ignore[arg-type]
        waited = time.monotonic() - t0
        assert ok, "the resent block was never acknowledged"
        assert got[:2] == [b"block-7", b"block-7"]
        assert sim.counts["state_resends"] >= 1
        assert waited < sim.cfg.ack_timeout_s
        sub.undeclare()
    finally:
        robot.close()
        daemon.close()


def test_without_an_answer_it_still_gives_up() -> None:
    port = free_port()
    robot = open_session(listen=[endpoint(port)])
    try:
        pub = robot.declare_publisher("t/state")
        sim = SimpleNamespace(cfg=SimpleNamespace(ack_timeout_s=2.5),
                              ack_cv=threading.Condition(), ack=-1,
                              counts={"state_resends": 0})
        assert not process.RobotProcess._wait_ack(sim, 3, pub, b"x")  # type: ignore[arg-type]
        assert sim.counts["state_resends"] >= 1  # every RESEND_S until the timeout
    finally:
        robot.close()
