"""The contact-episode block "acc": running push statistics, causal and reset per episode."""

from __future__ import annotations

import numpy as np

from tatic.features import accumulate
from tatic.features.spec import FeatureSpec

SPEC = FeatureSpec(blocks=("kin", "ws", "alg", "ctx", "loc", "acc"))
BASE = SPEC.base_names
ACC = accumulate.names("canonical")


def _row(f_norm: float, link: int, f_x: float = 1.0, d_hw: float = 0.0) -> np.ndarray:
    x = np.zeros(len(BASE))
    if link >= 0:
        x[BASE.index(f"link_{link}")] = 1.0
        x[BASE.index("f_norm")] = f_norm
        x[BASE.index("f_loc_x")] = f_x
        x[BASE.index("d_hw")] = d_hw
    return x


def _acc(rows: list[np.ndarray], contact: list[bool]) -> np.ndarray:
    return accumulate.batch(np.array(rows), np.array(contact), BASE, "canonical", 7,
                            SPEC.release_steps)


def test_spec_places_acc_last_and_only_on_request() -> None:
    # The default is the paper's 19 features and the rise (20), without acc.
    assert FeatureSpec().dim == 20 and "acc" not in FeatureSpec().blocks
    assert SPEC.names[-len(ACC):] == ACC and SPEC.dim == 19 + len(ACC)
    assert SPEC.all_names == BASE + ACC


def test_running_statistics_over_isolated_steps_since_onset() -> None:
    f = [4.0, 10.0, 7.0]
    rows = [_row(0, -1)] + [_row(v, 5, f_x=s, d_hw=0.1 * k)
                            for k, (v, s) in enumerate(zip(f, (1.0, 0.0, -1.0), strict=True))]
    rows.insert(3, _row(0, -1))  # a contact step with no isolated link
    contact = [False, True, True, True, True]
    a = _acc(rows, contact)
    assert np.all(a[0] == 0.0)  # before the onset
    last = dict(zip(ACC, a[-1], strict=True))
    assert last["acc_elapsed"] == 4 / accumulate.ELAPSED_SCALE
    assert last["acc_isolated"] == 3 / 4
    assert np.isclose(last["acc_mean_f_norm"], np.mean(f))
    assert np.isclose(last["acc_std_f_norm"], np.std(f))
    assert last["acc_max_f_norm"] == 10.0
    assert np.isclose(last["acc_mean_f_loc_x"], 0.0)
    assert np.isclose(last["acc_mean_d_hw"], 0.1)
    # Causal: the first contact step sees only itself.
    first = dict(zip(ACC, a[1], strict=True))
    assert first["acc_mean_f_norm"] == 4.0 and first["acc_max_f_norm"] == 4.0


def test_a_new_contact_episode_starts_from_zero() -> None:
    quiet = SPEC.release_steps
    rows = [_row(20.0, 3)] * 3 + [_row(0, -1)] * quiet + [_row(2.0, 3)]
    contact = [True] * 3 + [False] * quiet + [True]
    a = _acc(rows, contact)
    col = ACC.index("acc_max_f_norm")
    assert a[2, col] == 20.0
    assert np.all(a[3 + quiet - 1] == 0.0)  # the release step: the episode is over
    assert a[-1, col] == 2.0 and a[-1, ACC.index("acc_elapsed")] == 1 / 50
    # A gap shorter than the release keeps the episode (and its statistics) alive.
    short = [_row(20.0, 3)] * 3 + [_row(0, -1)] * 2 + [_row(2.0, 3)]
    b = _acc(short, [True] * 3 + [False] * 2 + [True])
    assert b[-1, col] == 20.0


def test_online_steps_equal_the_batch_form() -> None:
    rng = np.random.default_rng(3)
    n = 200
    contact = rng.random(n) < 0.6
    rows = [_row(float(rng.uniform(1, 30)), int(rng.integers(-1, 7)) if c else -1,
                 f_x=float(rng.normal())) for c in contact]
    acc = accumulate.Accumulator(BASE, "canonical", 7, SPEC.release_steps)
    online = np.array([acc.step(r, bool(c)) for r, c in zip(rows, contact, strict=True)])
    np.testing.assert_array_equal(online, _acc(rows, list(contact)))
