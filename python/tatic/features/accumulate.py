"""The contact-episode block "acc": running statistics of the push since its detected onset.

Beyond the paper's Eq. 17, and opt-in. The paper's blocks are instantaneous; the network
must integrate them over the push itself, while the gradient-boosted-trees baseline is given
summary statistics of the push and beats the TCN on benchmark v2. This block hands the
network those statistics causally (on v2 it did not close the gap: docs/results.md). At each
semantic step, over the steps since the contact episode's detected onset (the
`tatic.features.segment`, so the same episodes the daemon and the evaluation use): the elapsed
time, the running mean of the force direction and of the alignment / workspace cues, and the
running mean, standard deviation and maximum of the force magnitude. Outside a contact
episode it reads zeros.

One stateful implementation (`Accumulator.step`) serves the daemon; the offline form
(`batch`) runs the very same steps over a recorded stream, so online == offline exactly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tatic.features.segment import ONSET, RELEASE, ContactSegmenter

Array = NDArray[np.float64]

ELAPSED_SCALE = 50.0  # steps: the elapsed-time feature reads 1.0 one second after onset


def mean_sources(representation: str) -> tuple[str, ...]:
    """Base features whose running mean over the push enters the block."""
    force = ("f_loc_x", "f_loc_y", "f_loc_z") if representation == "canonical" else \
        ("f_w_x", "f_w_y", "f_w_z")
    return force + ("a_esc", "a_0", "a_1", "d_hw")


def names(representation: str) -> tuple[str, ...]:
    return (("acc_elapsed", "acc_isolated")
            + tuple(f"acc_mean_{n}" for n in mean_sources(representation))
            + ("acc_mean_f_norm", "acc_std_f_norm", "acc_max_f_norm"))


class Accumulator:
    """Causal per-step state of the acc block over one stream of base feature rows."""

    def __init__(self, base_names: tuple[str, ...], representation: str, n_links: int,
                 release_steps: int) -> None:
        self._mean_cols = np.array([base_names.index(n) for n in mean_sources(representation)])
        self._f_norm = base_names.index("f_norm")
        self._links = np.array([base_names.index(f"link_{j}") for j in range(n_links)])
        self._seg = ContactSegmenter(release_steps)
        self.dim = len(names(representation))
        self.reset()

    def reset(self) -> None:
        self._seg.reset()
        self._clear()

    def _clear(self) -> None:
        self._n = 0  # steps since the detected onset (inclusive)
        self._m = 0  # of those, steps with an isolated contact (a force estimate)
        self._sum = np.zeros(self._mean_cols.size)
        self._f_sum = 0.0
        self._f_sq = 0.0
        self._f_max = 0.0

    def step(self, x_base: Array, contact: bool) -> Array:
        ev = self._seg.step(bool(contact))
        if ev == ONSET:
            self._clear()
        elif not self._seg.active:
            if ev == RELEASE:
                self._clear()
            return np.zeros(self.dim)
        self._n += 1
        if contact and float(np.max(x_base[self._links])) > 0.5:
            self._m += 1
            self._sum += x_base[self._mean_cols]
            f = float(x_base[self._f_norm])
            self._f_sum += f
            self._f_sq += f * f
            self._f_max = max(self._f_max, f)
        m = max(self._m, 1)
        f_mean = self._f_sum / m
        f_std = float(np.sqrt(max(self._f_sq / m - f_mean * f_mean, 0.0)))
        return np.concatenate([[self._n / ELAPSED_SCALE, self._m / self._n], self._sum / m,
                               [f_mean, f_std, self._f_max]])


def batch(x_base: Array, contact: NDArray[np.bool_], base_names: tuple[str, ...],
          representation: str, n_links: int, release_steps: int) -> Array:
    """The acc block of a whole stream (T, D_base) -> (T, D_acc), by the online steps."""
    acc = Accumulator(base_names, representation, n_links, release_steps)
    out = np.zeros((x_base.shape[0], acc.dim))
    for t in range(x_base.shape[0]):
        out[t] = acc.step(x_base[t], bool(contact[t]))
    return out
