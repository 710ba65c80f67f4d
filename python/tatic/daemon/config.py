"""`tatic daemon` settings: shipped defaults (configs/daemon.toml), a user file on top."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tatic import config as tconfig
from tatic.adapt.config import AdaptConfig
from tatic.adapt.stop import TapConfig
from tatic.errors import TaticError
from tatic.intent.decision import ReviseParams
from tatic.intent.rules import RuleConfig
from tatic.planner import PlannerParams
from tatic.protocol.net import Security, TlsConfig, check_endpoint
from tatic.ros2.config import Ros2Config


@dataclass(frozen=True)
class NetworkConfig:
    """Endpoints, and what may leave loopback (tatic.protocol.net; docs/reliability.md)."""

    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    connect: tuple[str, ...] = ()
    allow_remote: bool = False  # endpoints off this machine: only with this, and tls/ ones
    tls: TlsConfig = field(default_factory=TlsConfig)
    access_control: str = ""  # a JSON5 file holding Zenoh's `access_control` section
    mode: str = "peer"  # "client" when every process connects to one router (a cell)

    @property
    def security(self) -> Security:
        return Security(self.allow_remote, self.tls, self.access_control)

    def validate(self, where: str) -> None:
        if self.mode not in ("peer", "client"):
            raise TaticError(f"config: {where}.mode must be peer or client")
        # At start-up, before anything opens: one clear line for a refused endpoint.
        for ep in self.listen:
            check_endpoint(ep, self.security, listen=True)
        for ep in self.connect:
            check_endpoint(ep, self.security)


@dataclass(frozen=True)
class ServiceConfig:
    robot: str = "arm0"
    # The arm it runs: a shipped robot (models/robots/NAME: "panda", "fr3") or a URDF path
    # (its .tatic.json next to it); compared with the estimator's and the model's (robots.py).
    robot_model: str = "panda"
    allow_robot_mismatch: bool = False  # run an estimator config calibrated on another arm
    prefix: str = ""  # empty: tatic/{robot}
    queue_size: int = 4096  # state messages buffered between the Zenoh callback and the worker
    stale_ms: float = 50.0  # no valid state for this long -> hold + degraded
    heartbeat_hz: float = 20.0
    poll_ms: float = 2.0  # worker nap when the queue is empty (0: wake per message)
    semantic_stride: int = 20  # 1 kHz samples per semantic step
    engine: str = "auto"  # "model": the shipped/`model` TCN; "rule": the baseline; "auto"
    model: str = ""  # path to a model (.safetensors/.json); empty: the shipped one
    task_file: str = ""  # a tatic.task/1 JSON file; else the task arrives on {prefix}/task
    dwell_s: float = 0.6  # time at a component before the next subtask
    log_events: str = ""  # optional JSON-lines file of every published intent event
    worker_stall_s: float = 5.0  # worker not round its loop this long -> hold, failed, exit 3
    intent_history: int = 100  # intent events a late or restarted subscriber can fetch (0: none)
    drop_log_interval_s: float = 10.0  # at most one log line per kind of bad input this often

    def validate(self, where: str) -> None:
        if not self.robot_model:
            raise TaticError(f"config: {where}.robot_model must name a robot or a URDF")
        if self.engine not in ("auto", "model", "rule"):
            raise TaticError(f"config: {where}.engine must be auto, model or rule")
        if self.queue_size < 1 or self.semantic_stride < 1:
            raise TaticError(f"config: {where} queue_size and semantic_stride must be >= 1")
        if not self.stale_ms > 0 or not self.heartbeat_hz > 0:
            raise TaticError(f"config: {where} stale_ms and heartbeat_hz must be > 0")
        if self.intent_history < 0:
            raise TaticError(f"config: {where}.intent_history must be >= 0")
        if not self.worker_stall_s > 0 or not self.drop_log_interval_s >= 0:
            raise TaticError(f"config: {where} worker_stall_s must be > 0 and "
                             "drop_log_interval_s >= 0")

    @property
    def key_prefix(self) -> str:
        return self.prefix or f"tatic/{self.robot}"


@dataclass(frozen=True)
class DaemonConfig:
    service: ServiceConfig = field(default_factory=ServiceConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    estimator: dict[str, Any] = field(default_factory=dict)
    adapt: AdaptConfig = field(default_factory=AdaptConfig)
    tap: TapConfig = field(default_factory=TapConfig)
    rule: RuleConfig = field(default_factory=RuleConfig)
    revise: ReviseParams = field(default_factory=ReviseParams)
    planner: PlannerParams = field(default_factory=PlannerParams)
    ros2: Ros2Config = field(default_factory=Ros2Config)


def default_config_path() -> Path:
    return Path(__file__).resolve().parent / "configs" / "daemon.toml"


def load_config(path: str | Path | None = None,
                overrides: dict[str, Any] | None = None) -> DaemonConfig:
    data = tconfig.load_toml(default_config_path())
    if path:
        data = tconfig.merge(data, tconfig.load_toml(path))
    if overrides:
        data = tconfig.merge(data, overrides)
    return tconfig.from_dict(DaemonConfig, data)
