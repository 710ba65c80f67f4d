"""From tatic_core's 1 kHz estimates to one `SemanticInput` per semantic window.

Semantic step t covers samples [t*S, (t+1)*S) (S = spec.semantic_stride, one force-fit
window). At its last sample: the detector's flag (any sample of the window in contact), the
isolated link (the estimator's link at the last sample, else the window's last isolated one),
and the constrained force / on-link position fit of Eq. 6-7 (`tatic_core.fit_contact`) of the
window's tau_ext on that link. The same `window_input` serves the streaming sampler (fed by
`ContactEstimator.step`) and the batch form (fed by `ContactEstimator.process`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.features.online import SemanticInput

Array = NDArray[np.float64]
TCP_OFFSET = 0.1034  # m along the Panda hand's z axis (the TCP the planner references)
HAND_FRAME = "panda_hand"


def default_estimator_config() -> dict[str, Any]:
    """The shipped estimator config (tatic.estimation), the one the shipped model used."""
    from tatic.estimation import load_estimator_config

    return dict(load_estimator_config(None))


def config_fingerprint(cfg: dict[str, Any]) -> str:
    text = json.dumps(cfg, sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def default_robot() -> Any:
    return load_robot("panda")


def load_robot(robot: str = "panda") -> Any:
    """A tatic_core.Robot: a shipped robot by name (models/robots/NAME), or a path to a URDF
    (its `<stem>.tatic.json` next to it). Its `.name` is the robot file's `robot`."""
    import tatic_core as tc
    from tatic import models
    from tatic.errors import TaticError

    if robot.endswith(".urdf") or "/" in robot:
        path = Path(robot)
        if not path.is_file():
            raise TaticError(f"robot URDF not found: {robot}")
    else:
        path = models.urdf_path(robot)
    try:
        return tc.Robot.from_urdf(str(path))
    except (ValueError, OSError) as exc:
        raise TaticError(f"cannot load robot {robot}: {exc}") from None


def hand_frame(robot: Any) -> str:
    """The hand frame the TCP hangs off: `{name}_hand` (panda_hand, fr3_hand), if the robot
    has it, else the Panda's name (an error from link_pose then names the robot's frames)."""
    name = f"{robot.name}_hand"
    return name if name in robot.frame_names else HAND_FRAME


def tcp_pose(robot: Any, q: Array) -> tuple[Array, Array]:
    """TCP orientation and position from the measured joints (forward kinematics). The
    Panda's and the FR3's hands both put the TCP 0.1034 m along the hand's z axis."""
    r, p = robot.link_pose(q, hand_frame(robot))
    return np.asarray(r), np.asarray(p) + TCP_OFFSET * np.asarray(r)[:, 2]


def fit_kwargs(est_config: dict[str, Any]) -> dict[str, Any]:
    kw: dict[str, Any] = {"f_max": float(est_config.get("F_max", 150.0)),
                          "reg": float(est_config.get("reg", 1e-6)),
                          "grid": int(est_config.get("grid", 21))}
    if est_config.get("isolation_weighted") and est_config.get("W_tau") is not None:
        kw["weights"] = [float(w) for w in est_config["W_tau"]]
    return kw


def window_input(robot: Any, fit_kw: dict[str, Any], stamp: float, q: Array, tau_ext: Array,
                 contact: NDArray[np.bool_], link: NDArray[np.int64],
                 v_ref: Array, posterior: Array | None = None) -> SemanticInput:
    """One semantic window's estimate; q, tau_ext (S,7), contact, link (S,), v_ref (3,);
    posterior (S,n): the estimator's link posterior per sample, if it has one (the input
    carries the row of the sample the link was taken from)."""
    import tatic_core as tc

    r_ee, p_ee = tcp_pose(robot, q[-1])
    in_contact = bool(np.any(contact))
    lk = -1
    post = None
    if in_contact:
        valid = np.flatnonzero((link >= 0) & contact)
        if valid.size:
            lk = int(link[valid[-1]])
            if posterior is not None:
                post = np.array(posterior[valid[-1]], dtype=float)
    force = np.zeros(3)
    point = np.zeros(3)
    s = 0.0
    if lk >= 0:
        fit = tc.fit_contact(robot, lk, q, tau_ext, **fit_kw)
        force = np.asarray(fit["f"], dtype=float)
        point = np.asarray(fit["point"], dtype=float)
        s = float(fit["s"])
    return SemanticInput(stamp=stamp, p_ee=p_ee, R_ee=r_ee, v_ref=np.asarray(v_ref, float),
                         contact=in_contact, link=lk, s=s, force=force, point=point,
                         link_posterior=post)


class SemanticSampler:
    """Buffers 1 kHz estimator output; every `stride` samples returns a SemanticInput."""

    def __init__(self, robot: Any, est_config: dict[str, Any], stride: int = 20) -> None:
        self.robot = robot
        self.stride = stride
        self._kw = fit_kwargs(est_config)
        self.reset()

    def reset(self) -> None:
        n = self.robot.dof
        self._post = np.zeros((self.stride, n))
        self._has_post = False
        self._q = np.zeros((self.stride, n))
        self._tau = np.zeros((self.stride, n))
        self._c = np.zeros(self.stride, bool)
        self._l = np.full(self.stride, -1, np.int64)
        self._i = 0

    def push(self, stamp: float, q: Array, tau_ext: Array, contact: bool, link: int,
             v_ref: Array, posterior: Array | None = None) -> SemanticInput | None:
        i = self._i
        self._q[i], self._tau[i], self._c[i], self._l[i] = q, tau_ext, contact, link
        if posterior is not None and contact and link >= 0:  # the only rows window_input reads
            self._post[i] = posterior
            self._has_post = True
        self._i += 1
        if self._i < self.stride:
            return None
        self._i = 0
        return window_input(self.robot, self._kw, stamp, self._q.copy(), self._tau.copy(),
                            self._c.copy(), self._l.copy(), v_ref,
                            self._post if self._has_post else None)


def batch_inputs(robot: Any, est_config: dict[str, Any], t: Array, q: Array,
                 est_out: dict[str, Any], v_ref: Array, stride: int) -> list[SemanticInput]:
    """Every semantic window of a recording from `ContactEstimator.process` output."""
    kw = fit_kwargs(est_config)
    contact = np.asarray(est_out["contact"]).astype(bool)
    link = np.asarray(est_out["link"]).astype(np.int64)
    tau_ext = np.asarray(est_out["tau_ext"])
    post = np.asarray(est_out["posterior"]) if "posterior" in est_out else None
    out = []
    for k in range(q.shape[0] // stride):
        w = slice(k * stride, (k + 1) * stride)
        last = (k + 1) * stride - 1
        out.append(window_input(robot, kw, float(t[last]), q[w], tau_ext[w], contact[w],
                                link[w], v_ref[last], None if post is None else post[w]))
    return out
