"""Overload (bounded): a burst of state far beyond the 1 kHz the daemon is built for. The
policy (docs/reliability.md): Zenoh's callback never blocks; the queue holds `queue_size`
messages and drops what does not fit (counted `queue_drops`); a hole longer than stale_ms in
what is processed is a gap (estimator restarted, hold until fresh). The daemon stays healthy,
every command it sends stays well-formed, and it serves normally right after."""

from __future__ import annotations

import subprocess
import sys
import time

from wire_robot import Robot, wait_alive

from tatic.protocol import wire
from tatic.protocol.net import endpoint, free_port


def test_a_burst_is_shed_counted_and_survived(tmp_path) -> None:
    cfg = tmp_path / "small_queue.toml"
    cfg.write_text("[service]\nqueue_size = 4\n")  # tiny, so a burst overflows it
    ep = endpoint(free_port())
    proc = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--listen", ep,
                             "--engine", "rule", "--config", str(cfg)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    robot = None
    try:
        assert "tatic daemon" in proc.stdout.readline()
        robot = Robot(ep)
        wait_alive(robot)
        robot.send(robot.records(20))  # lockstep: a baseline, acknowledged
        n_msgs, per = 3000, 5  # 15 000 records (15 s of robot time) as fast as we can put
        t0 = time.monotonic()
        for _ in range(n_msgs):
            robot.pub.put(wire.encode_state(robot.records(per, flags=0)))
        burst_s = time.monotonic() - t0
        # Wait until the daemon has worked through its queue (the counters stop moving).
        deadline = time.monotonic() + 30
        def seen(st: dict) -> tuple[int, int, int]:
            c = st["counters"]
            return c["received"], c["processed"], c["queue_drops"]

        st, prev = robot.status(), None
        while prev is None or seen(st) != seen(prev):
            assert time.monotonic() < deadline, st["counters"]
            time.sleep(0.5)
            prev, st = st, robot.status()
        c = st["counters"]
        print(f"burst: {n_msgs * per} records in {burst_s:.2f} s "
              f"({n_msgs * per / burst_s:.0f}/s); queue_drops {c['queue_drops']} messages, "
              f"processed {c['processed']}, gaps {c['gaps']}, late {c['late']}")
        assert st["health"] != "failed" and proc.poll() is None
        # Every message is either processed, dropped by the queue (counted), or, under load,
        # dropped by Zenoh's congestion control before it arrives (never blocking anyone).
        # A machine fast enough may keep up even with a tiny queue (seen on a quiet 2-core
        # VM): then nothing was shed and every record arrived; otherwise the shedding counted.
        sent = 20 + n_msgs * per
        assert c["queue_drops"] > 0 or c["received"] == sent, c
        assert c["received"] + c["queue_drops"] * per <= sent
        assert c["processed"] == c["received"] - c["duplicate"] - c["out_of_order"]
        for cmd in robot.cmds:  # whatever it sent during the burst is well-formed
            assert wire.parse_command(wire.dumps(cmd)) is not None
        # And right after, it serves normally: lockstep records acknowledged.
        robot.send(robot.records(20))
        robot.send(robot.records(20))
    finally:
        if robot is not None:
            robot.z.close()
        proc.terminate()
        proc.wait(timeout=15)
