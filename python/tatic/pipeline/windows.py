"""Estimator blocks -> one `SemanticInput` per semantic window, from tatic_core's own fit.

Semantic step t covers samples [t*S, (t+1)*S) (S = spec.semantic_stride). The estimator runs
over them in one `step_block` (streaming) or as rows of one `process` call (batch); either
way only the block's last sample is read: the detector flag over the block (any sample in
contact), the flag at its last sample, and the estimator's contact estimate (link, s, point,
force; the fit the estimator config asks for, e.g. the surface estimate with
`isolation = "posterior"`) with its link posterior.

Each contact window is fitted once, inside tatic_core, with tatic_core's config; nothing here
fits again. The estimator's windows start at the contact's onset (every `window` samples in
contact), so a semantic step carries the latest window that ended in it or before it, within
the same contact. A step before the contact's first window has `contact` True and no link
(`link` -1): the estimator has not localized the push yet. (Fitting that partial window on the
Eq. 5 pick of one sample, as the code before tatic.pipeline did, put a proximal link with no
lever arm at onset and estimates at the fit's bound f_max.)

The contact's rise (tatic_core's `rise`: how long the residual had been above a fraction of
its value at the detection) is known from the detection on, before the first window, and is
held with the contact like its estimate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.features.estimated import tcp_pose
from tatic.features.online import SemanticInput

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Estimate:
    """The estimator's contact estimate at a block's last sample."""

    link: int
    s: float
    force: Array  # (3,) world, N
    point: Array  # (3,) world
    posterior: Array  # (n,) link posterior


def from_result(r: Any) -> tuple[bool, bool, Estimate | None, float]:
    """(contact in the block, contact at its last sample, estimate, the contact's rise in s)
    of a step_block result."""
    fit = r.fit
    est = None
    if fit is not None:
        est = Estimate(int(fit["link"]), float(fit["s"]), np.asarray(fit["f"], float),
                       np.asarray(fit["point"], float), np.asarray(r.posterior, float))
    return bool(r.contact_samples > 0), bool(r.contact), est, float(r.rise)


def from_rows(out: dict[str, Any], start: int, stop: int
              ) -> tuple[bool, bool, Estimate | None, float]:
    """The same as `from_result` for rows [start, stop) of a `process` output."""
    last = stop - 1
    contact = out["contact"]
    est = None
    lk = int(out["fit_link"][last])
    if lk >= 0:
        est = Estimate(lk, float(out["fit_s"][last]), np.asarray(out["fit_f"][last], float),
                       np.asarray(out["fit_point"][last], float),
                       np.asarray(out["posterior"][last], float))
    return bool(np.any(contact[start:stop])), bool(contact[last]), est, float(out["rise"][last])


class Windows:
    """Per semantic window: the SemanticInput. Holds the current contact's latest estimate,
    so that the window in which the detector releases still names where the push was."""

    def __init__(self, robot: Any) -> None:
        self.robot = robot
        self.reset()

    def reset(self) -> None:
        self._held: Estimate | None = None
        self._rise = 0.0

    def input(self, stamp: float, q_last: Array, v_ref: Array, contact_any: bool,
              contact_last: bool, est: Estimate | None, rise: float = 0.0) -> SemanticInput:
        if contact_last:
            self._held = est  # the estimate of the contact going on (None before its window)
            self._rise = rise
        use = self._held if contact_any else None
        rise_now = self._rise if contact_any else 0.0
        if not contact_last:
            self._held = None  # the contact ended: its estimate goes with it
            self._rise = 0.0
        r_ee, p_ee = tcp_pose(self.robot, q_last)
        if use is None:
            return SemanticInput(stamp=stamp, p_ee=p_ee, R_ee=r_ee,
                                 v_ref=np.asarray(v_ref, float), contact=contact_any, link=-1,
                                 s=0.0, force=np.zeros(3), point=np.zeros(3), rise=rise_now)
        return SemanticInput(stamp=stamp, p_ee=p_ee, R_ee=r_ee, v_ref=np.asarray(v_ref, float),
                             contact=contact_any, link=use.link, s=use.s, force=use.force,
                             point=use.point, link_posterior=use.posterior, rise=rise_now)
