"""`tatic evaluate`'s parameter figures at the end of the push (`*_final`): the value the
daemon's adaptation ends on, since it follows the Slow and Guide heads while the push lasts."""

from __future__ import annotations

import numpy as np

from tatic.taxonomy import SLOW
from tatic.training.data import Table
from tatic.training.evaluate import EpisodeDecision, Streamed, params_metrics


def _table(contact: np.ndarray, speed: float) -> Table:
    n = contact.size
    one = np.zeros(1)
    return Table(names=[], part=np.array(["test"]), trajectory=np.zeros(1, np.int64),
                 person=np.zeros(1, np.int64), op=np.array([SLOW]),
                 onset_step=np.array([2]), offset_step=np.array([n]), cut_step=np.array([n]),
                 direction=np.zeros((1, 3)), magnitude=one + np.nan, speed=np.array([speed]),
                 safety=one + np.nan, target=np.array([-1]), start=np.array([0, n]),
                 x_all=np.zeros((n, 1)), E=np.tile(np.eye(3), (n, 1, 1)), contact=contact,
                 meta={})


def test_slow_ratio_is_read_at_the_last_flagged_step_not_the_release_tail() -> None:
    # Steps 0-1 free, 2-9 the detected push, 10-13 the release tail (no detection).
    contact = np.zeros(14, bool)
    contact[2:10] = True
    tab = _table(contact, speed=0.4)
    seg = (2, 14)
    spd = np.full(12, 0.9)  # the segment's 12 steps: wrong at the commit ...
    spd[7] = 0.4  # ... right at its last flagged step (step 9 = segment step 7) ...
    spd[8:] = 0.0  # ... and wrong again in the tail, which the adaptation never sees
    out = {"op": np.zeros((12, 5)), "spd": spd, "dir": np.zeros((12, 3)), "mag": np.zeros(12),
           "saf": np.zeros(12), "tgt": np.zeros((12, 2))}
    s = Streamed(0, [seg], [out], 0)
    d = EpisodeDecision("correct", SLOW, SLOW, 0, 3, 80.0, 0.9)
    p = params_metrics(tab, [s], [d], "canonical", e2e=True)
    assert p["slow_speed_rmse"] == 0.5
    assert p["slow_speed_rmse_final"] == 0.0
    assert p["counts"]["spd"] == 1


def test_final_never_reads_before_the_commit() -> None:
    # A push whose detection ended before the commit step: the final value is the commit's.
    contact = np.zeros(14, bool)
    contact[2:4] = True
    tab = _table(contact, speed=0.4)
    spd = np.full(12, 0.4)
    spd[:5] = 0.9
    out = {"op": np.zeros((12, 5)), "spd": spd, "dir": np.zeros((12, 3)), "mag": np.zeros(12),
           "saf": np.zeros(12), "tgt": np.zeros((12, 2))}
    p = params_metrics(tab, [Streamed(0, [(2, 14)], [out], 0)],
                       [EpisodeDecision("correct", SLOW, SLOW, 0, 4, 80.0, 0.9)], "canonical",
                       e2e=True)
    assert p["slow_speed_rmse_final"] == p["slow_speed_rmse"] == 0.5
