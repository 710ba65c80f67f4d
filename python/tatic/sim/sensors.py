"""What the arm measures: quantized encoders, the firmware's filtered velocity, noisy torques.

Applied after the physics (vectorised), which is exact here: the impedance loop feeds back the
true state, and the torque the joints really apply is what the torque sensors see, so the
recorded (q, qd, tau) are consistent with the motion whatever noise is added on top.
Values and sources: docs/dataset.md, "Sensors".
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

import tatic_core as tc
from tatic.sim.config import SensorConfig

Array = NDArray[np.float64]


def encoder_resolution(cfg: SensorConfig) -> float:
    return 2.0 * np.pi / float(2**cfg.encoder_bits)


def measure_position(q: Array, cfg: SensorConfig, rng: np.random.Generator) -> Array:
    res = encoder_resolution(cfg)
    noisy = q / res + cfg.encoder_noise_counts * rng.standard_normal(q.shape)
    return np.round(noisy) * res


def firmware_velocity(q_meas: Array, cfg: SensorConfig, dt: float,
                      qd0: Array | None = None) -> Array:
    """Backward difference of the encoder reading, then a causal first-order low-pass."""
    raw = np.empty_like(q_meas)
    raw[0] = 0.0 if qd0 is None else qd0
    raw[1:] = np.diff(q_meas, axis=0) / dt
    a = 1.0 - np.exp(-2.0 * np.pi * cfg.velocity_cutoff_hz * dt)
    # tatic_core's loop: the same IEEE operations in the same order as the row-wise numpy
    # update (y += a * (x - y)), so the same bits, at 1 % of the cost of a Python loop
    # (tests/test_generator_exact.py).
    return tc.lowpass_first_order(raw, float(a))


def measure_torque(tau: Array, cfg: SensorConfig, rng: np.random.Generator) -> tuple[Array,
                                                                                    Array]:
    """Returns (tau_meas, bias): white noise + a per-episode offset + a slow drift."""
    n = tau.shape[0]
    bias = np.asarray(cfg.torque_bias_std) * rng.standard_normal(7)
    walk = np.cumsum(rng.standard_normal((n, 7)), axis=0) * (cfg.torque_drift_std / np.sqrt(n))
    white = np.asarray(cfg.torque_noise_std) * rng.standard_normal((n, 7))
    return tau + bias + walk + white, bias
