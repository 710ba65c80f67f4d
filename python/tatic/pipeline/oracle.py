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


def is_oracle(est_config: dict[str, Any]) -> bool:
    """Whether this estimator config asks for ground-truth features; any other value of the
    key is an error (a typo must not fall back to the estimator silently)."""
    if ORACLE_KEY not in est_config:
        return False
    if est_config[ORACLE_KEY] != TRUTH or len(est_config) != 1:
        raise TaticError(f"estimator config: {ORACLE_KEY!r} must be {TRUTH!r} and the only "
                         f"key (ground-truth features use no estimator), got {est_config}")
    return True


def truth_features(path: str | Path, spec: FeatureSpec, robot: Any) -> EpisodeFeatures:
    """One simulated episode's features with the estimator replaced by the truth."""
    import h5py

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
    windows = Windows(robot)
    inputs = []
    for k in range(rec.q.shape[0] // S):
        last = (k + 1) * S - 1
        c_any = bool(contact[k * S:last + 1].any())
        c_last = bool(contact[last])
        est = None
        if c_last and link[last] >= 0:
            post = np.zeros(n)
            post[int(link[last])] = 1.0
            # The on-link position is the push's; a tap's is not recorded, so mid-link.
            s = s_push if push[last] else 0.5
            est = Estimate(int(link[last]), s, force[last], point[last], post)
        inputs.append(windows.input(float(rec.t[last]), rec.q[last], rec.v_ref[last], c_any,
                                    c_last, est))
    return features_from_inputs(spec, inputs, rec.ctx)
