"""The arm's sensors one sample at a time (same model as tatic.sim.sensors, streaming)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tatic.sim import sensors
from tatic.sim.config import SensorConfig

Array = NDArray[np.float64]


class StreamingSensors:
    def __init__(self, cfg: SensorConfig, dt: float, rng: np.random.Generator,
                 horizon_samples: int = 60000) -> None:
        self.cfg = cfg
        self.dt = dt
        self.rng = rng
        self.res = sensors.encoder_resolution(cfg)
        self.a = 1.0 - np.exp(-2.0 * np.pi * cfg.velocity_cutoff_hz * dt)
        self.bias = np.asarray(cfg.torque_bias_std) * rng.standard_normal(7)
        self.walk = np.zeros(7)
        # The batch model spreads the drift over one episode; a long run uses the horizon.
        self.walk_step = cfg.torque_drift_std / np.sqrt(horizon_samples)
        self.white = np.asarray(cfg.torque_noise_std)
        self.q_prev: Array | None = None
        self.qd = np.zeros(7)

    def measure(self, q: Array, tau: Array) -> tuple[Array, Array, Array]:
        c, rng = self.cfg, self.rng
        qm = np.round(q / self.res + c.encoder_noise_counts * rng.standard_normal(7)) * self.res
        raw = np.zeros(7) if self.q_prev is None else (qm - self.q_prev) / self.dt
        self.q_prev = qm
        self.qd = self.qd + self.a * (raw - self.qd)
        self.walk += self.walk_step * rng.standard_normal(7)
        taum = tau + self.bias + self.walk + self.white * rng.standard_normal(7)
        return qm, self.qd.copy(), taum
