"""Ground-truth features: the estimator replaced by the simulator's truth (an oracle).

What the intent model would read if detection, isolation and the force fit were perfect: per
semantic window, the detector flag is the true contact (the push and the resume taps), the
link, contact point and force are the simulator's, and everything else (the TCP from the
measured joints, the reference velocity, the task context, the canonical frame and every
feature block) is computed exactly as on the estimated path (`tatic.pipeline.episode`). It
measures what the estimator costs the model: the same learner trained and scored on these
features against the estimated ones (the intent-model issue's "estimator's cost").

Selected by an estimator config `{"oracle": "truth"}` (a TOML `[estimator]` table with only
`oracle = "truth"`), which `tatic train`, `tatic evaluate` and the study pass through to the
feature tables; it has its own fingerprint, so its features are cached apart. Simulated
datasets only (an imported recording has no truth), and never the daemon's: tatic_core
refuses the key, so a daemon given this config does not start.

Partial oracles split the estimator's cost by stage: `truth = [...]` names the parts taken
from the simulator, among "detect" (the contact flags), "link" (link, on-link position,
contact point, posterior) and "force" (the force vector); the other parts are the estimator's,
run with the config's remaining keys (e.g. the shipped `[estimator]` table plus the two oracle
keys). Where the truth has nothing for a window (the push has ended while the detector still
holds) the estimator's value is used; where the estimator has nothing (before the contact's
first window) the window has no estimate, as on the estimated path, so a partial oracle never
localizes earlier than the estimator does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tatic.errors import TaticError
from tatic.features.dataset import EpisodeFeatures, features_from_inputs
from tatic.features.spec import FeatureSpec
from tatic.pipeline.episode import read_recording
from tatic.pipeline.windows import Estimate, Windows

ORACLE_KEY = "oracle"
TRUTH = "truth"
PARTS_KEY = "truth"
PARTS = ("detect", "link", "force")


def is_oracle(est_config: dict[str, Any]) -> bool:
    """Whether this estimator config asks for ground-truth features; any other value of the
    key is an error (a typo must not fall back to the estimator silently)."""
    if ORACLE_KEY not in est_config:
        return False
    parts = truth_parts(est_config)
    if est_config[ORACLE_KEY] != TRUTH or (parts == PARTS and len(est_config) != 1):
        raise TaticError(f"estimator config: {ORACLE_KEY!r} must be {TRUTH!r} and the only "
                         f"key (ground-truth features use no estimator), got {est_config}")
    return True


def truth_parts(est_config: dict[str, Any]) -> tuple[str, ...]:
    """The parts an oracle config takes from the truth (all of them without a `truth` key)."""
    raw = est_config.get(PARTS_KEY, list(PARTS))
    if isinstance(raw, str) or not all(isinstance(p, str) for p in raw):
        raise TaticError(f"estimator config: {PARTS_KEY!r} must be a list among {PARTS}")
    bad = sorted(set(raw) - set(PARTS))
    if bad or not raw:
        raise TaticError(f"estimator config: {PARTS_KEY!r} must name some of {PARTS}, "
                         f"got {list(raw)}")
    return tuple(p for p in PARTS if p in raw)


def estimator_part(est_config: dict[str, Any]) -> dict[str, Any]:
    """The estimator's own keys of a partial oracle config."""
    return {k: v for k, v in est_config.items() if k not in (ORACLE_KEY, PARTS_KEY)}


def _pick(first: Estimate | None, other: Estimate | None) -> Estimate | None:
    return first if first is not None else other


def _mix(parts: tuple[str, ...], e_true: Estimate | None, e_est: Estimate | None
         ) -> Estimate | None:
    loc = _pick(e_true, e_est) if "link" in parts else e_est
    frc = _pick(e_true, e_est) if "force" in parts else e_est
    if loc is None or frc is None:
        return None
    return Estimate(loc.link, loc.s, frc.force, loc.point, loc.posterior)


def truth_features(path: str | Path, spec: FeatureSpec, robot: Any,
                   est_config: dict[str, Any] | None = None) -> EpisodeFeatures:
    """One simulated episode's features with the estimator replaced by the truth (in part,
    with a partial oracle config)."""
    import h5py

    from tatic.estimation.config import make_estimator
    from tatic.pipeline.windows import from_rows

    rec = read_recording(path)
    with h5py.File(path, "r") as f:
        if "truth" not in f or "force" not in f["truth"]:
            raise TaticError(f"{path}: no simulator truth (an imported recording?); "
                             "ground-truth features need a generated episode")
        tr = f["truth"]
        push = tr["contact"][:].astype(bool)
        taps = tr["taps"][:].astype(bool) if "taps" in tr else np.zeros_like(push)
        link = tr["link"][:].astype(np.int64)
        force = tr["force"][:].astype(float)
        point = tr["point"][:].astype(float)
        s_push = float(tr.attrs.get("s", 0.5))
    contact = push | taps
    n = robot.dof
    S = spec.semantic_stride
    parts = PARTS if est_config is None else truth_parts(est_config)
    nb = rec.q.shape[0] // S
    out = None
    if parts != PARTS:
        est_obj = make_estimator(robot, estimator_part(est_config or {}))
        out = est_obj.process(rec.q[:nb * S], rec.qd[:nb * S], rec.tau[:nb * S],
                              T=rec.t[:nb * S])
    windows = Windows(robot)
    inputs = []
    for k in range(nb):
        last = (k + 1) * S - 1
        c_any = bool(contact[k * S:last + 1].any())
        c_last = bool(contact[last])
        est, rise = None, 0.0  # the true contact starts at the push: no rise before it
        if c_last and link[last] >= 0:
            post = np.zeros(n)
            post[int(link[last])] = 1.0
            # The on-link position is the push's; a tap's is not recorded, so mid-link.
            s = s_push if push[last] else 0.5
            est = Estimate(int(link[last]), s, force[last], point[last], post)
        if out is not None:
            e_any, e_last, e_est, e_rise = from_rows(out, k * S, last + 1)
            if "detect" not in parts:
                c_any, c_last, rise = e_any, e_last, e_rise
            est = _mix(parts, est, e_est)
        inputs.append(windows.input(float(rec.t[last]), rec.q[last], rec.v_ref[last], c_any,
                                    c_last, est, rise))
    return features_from_inputs(spec, inputs, rec.ctx)
