"""Detector calibration from free motion: per-joint noise -> W_tau, theta_tau, tau_th.

A real arm is calibrated the same way: record it moving with nobody touching it, measure how
large the external-torque estimate gets on its own, and set the thresholds just above that.
Here the free motion is the part of each generated episode outside the human's contact.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from tatic.errors import TaticError

SETTLE_SAMPLES = 300  # filters and observers start from rest; skip their first 0.3 s
RELEASE_SAMPLES = 300  # the arm rings for a while after a release


def _free_motion(data: Path, subset: str, max_episodes: int | None
                 ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    from tatic.sim.benchmark import _episode_files, contact_end

    files = _episode_files(data, subset)[:max_episodes]
    if not files:
        raise TaticError(f"no episodes in {data} (subset {subset})")
    out = []
    for path in files:
        with h5py.File(path, "r") as f:
            q, qd, tau = f["signals/q"][:], f["signals/qd"][:], f["signals/tau_meas"][:]
            on, off = int(f["truth"].attrs["onset"]), contact_end(f["truth"])
        free = np.ones(len(q), dtype=bool)
        free[:SETTLE_SAMPLES] = False
        free[on:off + RELEASE_SAMPLES] = False
        out.append((q, qd, tau, free))
    return out


def _rms(robot: Any, cfg: dict[str, Any], recs: list) -> tuple[np.ndarray, int]:
    import tatic_core as tc

    sq = np.zeros(robot.dof)
    count = 0
    for q, qd, tau, free in recs:
        te = tc.ContactEstimator(robot, cfg).process(q, qd, tau)["tau_ext"][free]
        sq += (te**2).sum(axis=0)
        count += len(te)
    return np.sqrt(sq / max(count, 1)), count


def identify_friction(robot: Any, cfg: dict[str, Any], recs: list) -> dict[str, Any]:
    """Viscous and Coulomb friction per joint from free motion: the residual left by the
    current friction model is regressed, joint by joint, on [qd, tanh(qd / v_c)], and the
    coefficients corrected by what it finds (clamped at >= 0). Reads measured q, qd and tau
    only: a real arm's calibration run provides the same."""
    import tatic_core as tc

    fr = tc.ContactEstimator(robot, cfg).config["friction"]
    vc = float(fr["coulomb_velocity"])
    n = robot.dof
    ata = np.zeros((n, 2, 2))
    atb = np.zeros((n, 2))
    for q, qd, tau, free in recs:
        te = tc.ContactEstimator(robot, cfg).process(q, qd, tau)["tau_ext"][free]
        v = qd[free]
        for j in range(n):
            a = np.c_[v[:, j], np.tanh(v[:, j] / vc)]
            ata[j] += a.T @ a
            atb[j] += a.T @ te[:, j]
    visc, coul = np.asarray(fr["viscous"], float), np.asarray(fr["coulomb"], float)
    for j in range(n):
        # The sign convention: tau_ext = model + tau_f - tau_meas, so a residual that grows
        # with qd means the model's friction is too high by that much.
        dv, dc = np.linalg.lstsq(ata[j] + 1e-9 * np.eye(2), atb[j], rcond=None)[0]
        visc[j] = max(visc[j] - dv, 0.0)
        coul[j] = max(coul[j] - dc, 0.0)
    return {"viscous": visc.tolist(), "coulomb": coul.tolist(), "coulomb_velocity": vc}


def calibrate(data: Path, observer: str = "residual", subset: str = "train",
              max_episodes: int | None = None, k_tau: float = 3.0, margin: float = 1.25,
              base: dict[str, Any] | None = None,
              friction: bool = False) -> dict[str, Any]:
    """Returns an estimator config: W_tau = 1 / RMS of free-motion tau_ext per joint (so eta is
    whitened), tau_th = k_tau * RMS, and threshold = margin * the largest eta_bar seen in free
    motion. RMS rather than std, because model error leaves a pose-dependent bias that the
    detector has to tolerate just like noise. `friction`: first identify joint friction from
    the same free motion (`identify_friction`). `base` keys (e.g. bias_time, isolation) are
    kept and apply during calibration."""
    import tatic_core as tc
    from tatic.sim.robot_files import default_urdf

    robot = tc.Robot.from_urdf(str(default_urdf()))
    cfg: dict[str, Any] = dict(base or {}) | {"observer": observer}
    recs = _free_motion(data, subset, max_episodes)
    bias_time = float(cfg.get("bias_time", 0.0))
    cfg["bias_time"] = 0.0
    rms_before, _ = _rms(robot, cfg, recs)
    if friction:
        cfg["friction"] = identify_friction(robot, cfg, recs)
    rms, count = _rms(robot, cfg, recs)
    if bias_time > 0.0:
        # The bias estimate freezes while a joint exceeds tau_th, so it needs thresholds from
        # a first pass without it; the noise left after it is what the detector then sees.
        # The posterior keeps the uncompensated noise units: in contact the bias is frozen at
        # its pre-contact pose, so the model error it removed comes back as the arm moves.
        cfg |= {"tau_th": (k_tau * rms).tolist(), "bias_time": bias_time,
                "posterior_weights": (1.0 / rms).tolist()}
        rms, count = _rms(robot, cfg, recs)
    cfg |= {"W_tau": (1.0 / rms).tolist(), "tau_th": (k_tau * rms).tolist(), "threshold": 1e9}
    peak = 0.0
    for q, qd, tau, free in recs:
        eta_bar = tc.ContactEstimator(robot, cfg).process(q, qd, tau)["eta_bar"]
        peak = max(peak, float(eta_bar[free].max()))
    cfg["threshold"] = margin * peak
    cfg["_calibration"] = {
        "data": str(data), "subset": subset, "episodes": len(recs),
        "free_motion_s": count * 1e-3, "tau_ext_rms": rms.tolist(),
        "tau_ext_rms_uncompensated": rms_before.tolist(), "friction_identified": friction,
        "eta_bar_peak_free": peak, "k_tau": k_tau, "margin": margin, "robot": robot.name,
    }
    return cfg


def to_toml(cfg: dict[str, Any]) -> str:
    info = cfg.get("_calibration", {})
    lines = ["# tatic_core estimator config written by `tatic dataset calibrate`.",
             f"# {json.dumps(info)}", "[estimator]"]
    if info.get("robot"):  # the robot it was calibrated on (not a tatic_core key)
        lines.append(f'robot = "{info["robot"]}"')
    for key, value in cfg.items():
        if key.startswith("_"):
            continue
        if isinstance(value, bool):
            lines.append(f"{key} = {'true' if value else 'false'}")
        elif isinstance(value, str):
            lines.append(f'{key} = "{value}"')
        elif isinstance(value, dict):
            inner = ", ".join(
                f"{k} = [{', '.join(f'{x:.6g}' for x in v)}]" if isinstance(v, list)
                else f"{k} = {v:.6g}" for k, v in value.items())
            lines.append(f"{key} = {{ {inner} }}")
        elif isinstance(value, list):
            lines.append(f"{key} = [{', '.join(f'{v:.6g}' for v in value)}]")
        else:
            lines.append(f"{key} = {value:.6g}" if isinstance(value, float) else
                         f"{key} = {value}")
    return "\n".join(lines) + "\n"
