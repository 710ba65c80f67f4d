"""Zenoh shared memory stays off in every tatic session (`tatic.protocol.net.session_config`,
the shipped zenohd config): with it on, a daemon maps each robot process's 16 MB pool and
keeps it (eclipse-zenoh/zenoh#2787), so a daemon that outlives robot restarts grew by
16-20 MB per restart in the soak, and the pools' files were left in /dev/shm.

The process test is the soak's situation in a few seconds: one daemon, three robot
*processes* in turn, each sending state blocks larger than Zenoh's 3 KB shared-memory
threshold. With shared memory on, the daemon's address space holds a /dev/shm/*.zenoh mapping
after the first robot (and one more per robot); with it off, none."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from soak import rss_mb
from wire_robot import Robot, start_daemon, wait_alive

from tatic.protocol import wire
from tatic.protocol.net import endpoint, free_port, session_config

ROBOT = """
import sys
sys.path.insert(0, {tests!r})
from wire_robot import Robot
r = Robot({ep!r})
for _ in range(40):
    r.send(r.records(20))  # 20 records: over Zenoh's 3 KB shared-memory threshold
r.z.close()
"""


def _shm_maps(pid: int) -> list[str]:
    return [line.split()[-1] for line in Path(f"/proc/{pid}/maps").read_text().splitlines()
            if "/dev/shm/" in line and "zenoh" in line]


def test_the_session_config_turns_shared_memory_off() -> None:
    cfg = session_config(connect=[endpoint(free_port())])
    assert json.loads(cfg.get_json("transport/shared_memory/enabled")) is False


def test_the_shipped_router_config_turns_shared_memory_off() -> None:
    text = (Path(__file__).resolve().parents[1] / "python/tatic/daemon/configs/router.json5"
            ).read_text()
    assert "shared_memory: { enabled: false }" in text


def test_a_daemon_maps_no_robot_memory_across_robot_restarts() -> None:
    assert len(wire.encode_state(wire.empty_states(20))) > 3072
    ep = endpoint(free_port())
    daemon = start_daemon(ep)
    try:
        obs = Robot(ep)
        wait_alive(obs)
        rss = []
        for _ in range(3):
            code = ROBOT.format(tests=str(Path(__file__).resolve().parent), ep=ep)
            subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
            assert obs.status()["counters"]["processed"] > 0
            rss.append(rss_mb(daemon.pid))
            assert _shm_maps(daemon.pid) == [], "the daemon mapped a robot's shared memory"
        # Three robot processes: with shared memory on this grew by about 16 MB per robot.
        assert rss[-1] - rss[0] < 8.0, rss
        obs.z.close()
    finally:
        daemon.terminate()
        daemon.wait(15)
