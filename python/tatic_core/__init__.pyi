"""Type stubs of the Rust extension. Units SI, world z up, arrays float64 numpy.

Batched forms take (N, n) and return (N, ...). Bad input raises ValueError.

Threads: every read-only `Robot` method takes a workspace from a per-robot pool for the
duration of the call, so one Robot may be used from any number of threads at once (batched
calls release the GIL). Only the setters (`gravity`, `set_friction`, `set_contact_segment`)
need exclusive access. A `ContactEstimator` holds the state of one stream: use one per
thread (two threads stepping the same estimator get "Already borrowed").

Streaming (a 1 kHz daemon):
    est = ContactEstimator(robot, config)
    r = est.step_block(Q, QD, TAU, T=t)   # one semantic step (e.g. 20 samples), one FFI call
    r.contact, r.link, r.posterior, r.settled, r.tau_ext, r.eta_bar
    if r.fit_new: r.fit                   # the estimate from the window that just ended
Gaps: with `t` (timestamps) or `dt`, a sample is integrated over its real period; a period
above `max_gap` (default 0.02 s) restarts the observer and the detector as `reset()` does,
keeping the free-motion bias estimate, and the result says `gap=True`. A timestamp that does
not increase is a ValueError. Without `t`/`dt` every sample is taken to be `dt` after the last.
Use one time mode per stream: a `t` after untimed samples is measured from the last `t`.
No stale values: `fit` is None outside a contact and before its first window, and is cleared
at release together with the posterior and the picks.
"""

from os import PathLike
from typing import Any, TypedDict

import numpy as np
import numpy.typing as npt

__version__: str
CONFIG_KEYS: list[str]

ArrayLike = npt.ArrayLike
F64 = npt.NDArray[np.float64]
Link = str | int

class FitResult(TypedDict):
    link: int
    s: float
    f: F64
    cost: float
    point: F64

class IsolationResult(FitResult):
    costs: list[float]

class Robot:
    @staticmethod
    def from_urdf(
        path: str | PathLike[str],
        joints: list[str] | None = None,
        robot_file: str | PathLike[str] | None = None,
    ) -> Robot: ...
    @staticmethod
    def from_urdf_string(
        text: str, joints: list[str] | None = None, robot_file_text: str | None = None
    ) -> Robot: ...
    @property
    def name(self) -> str: ...
    @property
    def dof(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def link_names(self) -> list[str]: ...
    @property
    def frame_names(self) -> list[str]: ...
    @property
    def gravity(self) -> F64: ...
    @gravity.setter
    def gravity(self, g: ArrayLike) -> None: ...
    @property
    def friction(self) -> dict[str, Any]: ...
    def set_friction(
        self, viscous: list[float], coulomb: list[float], coulomb_velocity: float = 0.02
    ) -> None: ...
    def friction_torque(self, qd: ArrayLike) -> F64: ...
    def contact_segment(self, link: Link) -> tuple[F64, F64, float]: ...
    def set_contact_segment(
        self, link: Link, a: ArrayLike, b: ArrayLike, radius: float
    ) -> None: ...
    def rnea(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> F64: ...
    def mass_matrix(self, q: ArrayLike) -> F64: ...
    def nonlinear_effects(self, q: ArrayLike, qd: ArrayLike) -> F64: ...
    def gravity_torque(self, q: ArrayLike) -> F64: ...
    def coriolis_matrix(self, q: ArrayLike, qd: ArrayLike) -> F64: ...
    def link_pose(self, q: ArrayLike, link: Link) -> tuple[F64, F64]: ...
    def point_jacobian(self, q: ArrayLike, link: Link, point: ArrayLike) -> F64: ...

class ContactFitResult(TypedDict):
    """The estimator's latest contact estimate (`StepResult.fit`)."""

    kind: str  # "surface" (isolation="posterior") or "centreline" (paper Eq. 6-7)
    link: int
    s: float  # along the link's segment, 0 = a, 1 = b (beyond on the end caps)
    angle: float  # around the segment (rad); NaN for a centreline fit
    point_link: F64  # (3,) contact point, link frame
    point: F64  # (3,) contact point, world, at the window's last sample
    f: F64  # (3,) force applied to the robot, world (N)
    cost: float  # surface: the window's cost in W_tau noise units; centreline: Nm^2
    push: bool  # surface: the friction-cone push hypothesis won (False: grasp/pull)
    sample: int  # estimator sample count at the window's end
    new: bool  # the window ended at this step (same as StepResult.fit_new)

class StepResult:
    """One sample's result, or (from `step_block`) the block's last sample with the block's
    events folded in: `fit_new` and `gap` are true if any sample of the block had them."""

    @property
    def tau_ext(self) -> F64: ...
    @property
    def eta(self) -> float: ...
    @property
    def eta_bar(self) -> float: ...
    @property
    def contact(self) -> bool: ...
    @property
    def link(self) -> int:
        """The pick per `isolation` (-1 without contact); before the contact's first window,
        the Eq. 5 pick."""
    @property
    def link_rule(self) -> int:
        """Eq. 5 pick at this sample."""
    @property
    def link_fit(self) -> int:
        """Fit-rule pick (isolation "fit" or "posterior"), held between windows."""
    @property
    def link_post(self) -> int:
        """Posterior pick, held between windows; -1 before the contact's first window."""
    @property
    def posterior(self) -> F64:
        """(n,) posterior over links: uniform at onset, updated every window, zeros without
        contact."""
    @property
    def settled(self) -> bool:
        """The same pick for `settle_windows` windows (and, with isolation "posterior", at
        least `settle_prob` posterior on it)."""
    @property
    def fit_new(self) -> bool: ...
    @property
    def fit(self) -> ContactFitResult | None: ...
    @property
    def gap(self) -> bool:
        """The estimator restarted at this sample (or in this block) after a gap > max_gap."""
    @property
    def dt(self) -> float:
        """The period the (last) sample was integrated over (s)."""
    @property
    def rise(self) -> float:
        """The current contact's rise (s; 0 without contact): from its detection back to the
        last sample whose ||W_tau tau_ext|| was below `rise_fraction` of its value at the
        detection, at most `rise_horizon`."""
    @property
    def samples(self) -> int:
        """Samples in the block (1 for `step`)."""
    @property
    def contact_samples(self) -> int: ...
    @property
    def onset(self) -> bool:
        """A contact started within the block (`step_block` only)."""
    @property
    def release(self) -> bool:
        """A contact ended within the block (`step_block` only)."""
    @property
    def eta_bar_max(self) -> float: ...

class LastFitResult(IsolationResult):
    weighted: bool  # always False: this is the paper's unweighted fit
    costs_weighted: bool  # whether "costs" (the fit rule's candidates) were W_tau-weighted

class ContactEstimator:
    def __init__(self, robot: Robot, config: dict[str, Any] | None = None) -> None: ...
    @property
    def config(self) -> dict[str, Any]: ...
    @property
    def bias(self) -> F64:
        """(n,) free-motion bias subtracted from tau_ext (zeros unless bias_time > 0)."""
    @property
    def evidence(self) -> F64:
        """(n,) accumulated surface evidence of the current contact (noise units)."""
    def reset(self) -> None: ...
    def step(
        self,
        q: ArrayLike,
        qd: ArrayLike,
        tau_meas: ArrayLike,
        qdd: ArrayLike | None = None,
        *,
        dt: float | None = None,
        t: float | None = None,
    ) -> StepResult:
        """One sample; `dt` (s since the last) or `t` (timestamp, s), not both."""
    def step_block(
        self,
        Q: ArrayLike,
        QD: ArrayLike,
        TAU: ArrayLike,
        QDD: ArrayLike | None = None,
        T: ArrayLike | None = None,
    ) -> StepResult:
        """A block (N, n) in one call, identical to N `step` calls; `T` (N,) timestamps.
        Contiguous float64 inputs are read in place; the result is the only allocation."""
    def process(
        self,
        Q: ArrayLike,
        QD: ArrayLike,
        TAU: ArrayLike,
        QDD: ArrayLike | None = None,
        T: ArrayLike | None = None,
    ) -> dict[str, Any]:
        """A recording; keys: tau_ext (N, n), posterior (N, n), evidence (N, n; NaN outside
        an estimate), eta, eta_bar, contact, link, link_rule, link_fit, link_post, gap,
        fit_new, settled, dt, rise (N,), and the held latest estimate fit_link (N,; -1 none),
        fit_s, fit_cost (N,), fit_point, fit_point_link, fit_f (N, 3; NaN none)."""
    def last_fit(self) -> LastFitResult | None:
        """The paper's Eq. 6-7 fit (unweighted, centreline) on the chosen link over the last
        window of the current contact, whatever `isolation_weighted` says; None outside a
        contact."""
    def estimate(self) -> ContactFitResult | None:
        """The current contact's latest estimate (as `StepResult.fit`)."""

F32 = npt.NDArray[np.float32]

class Forest:
    """The trees intent engine's evaluator (tatic.intent.trees): boosted regression trees
    over one summary row, each adding its leaf to one raw output column.

    `weights`: the trees safetensors' tensors by name (`nodes.feature`, `nodes.threshold`,
    `nodes.left`, `nodes.right`, `nodes.value`, `nodes.missing_left`, `nodes.is_leaf`,
    `trees.offset`, `trees.output`, `baseline`); `n_features`: the row length. A damaged
    forest (a child that is not a later node of its tree, a feature or output column out of
    range, a NaN threshold, a non-finite leaf) is a ValueError. A split sends x left when
    x <= threshold and NaN to its `missing_left` side; the sums run in tree order in float64,
    so the outputs are the numpy reference's bits.
    """

    def __init__(self, weights: dict[str, npt.NDArray[Any]], n_features: int) -> None: ...
    def raw_one(self, x: ArrayLike, out: F64 | None = None) -> F64:
        """Raw scores (n_out,) of one row (n_features,); with `out` (writable contiguous
        float64 (n_out,)) written there and `out` returned: no allocation."""
    def raw(self, x: ArrayLike) -> F64:
        """Raw scores (n, n_out) of the rows of x (n, n_features)."""
    @property
    def n_trees(self) -> int: ...
    @property
    def n_nodes(self) -> int: ...
    @property
    def n_features(self) -> int: ...
    @property
    def n_out(self) -> int: ...
    @property
    def depth(self) -> int:
        """Splits on the longest root-to-leaf path."""
    def stream(self, dim: int) -> TreesStream:
        """A streaming state for `dim` features per step (the forest must read their running
        summary: 5 dim + 1 values, else ValueError)."""

class TreesStream:
    """A trees engine's streaming state (tatic.intent.trees.TreesStream's Rust path): the
    running summary of the steps so far (per feature mean, population std, min, max, last,
    then the count: the numpy `RunningSummary`'s float64 operations, NaN carried by min and
    max as numpy does) and the forest that reads it."""

    def step(self, x: ArrayLike, out: F64 | None = None) -> F64:
        """x (dim,) -> the forest's raw scores (n_out,) on the summary including x; with
        `out` (writable contiguous float64 (n_out,)) written there and `out` returned."""
    def reset(self) -> None:
        """Back to no steps (at every contact onset)."""
    @property
    def steps(self) -> int: ...
    @property
    def dim(self) -> int: ...

class TcnStream:
    """The intent TCN's streaming step (tatic.intent.stream), one call per semantic step.

    `weights`: the BN-folded float32 tensors of `tatic.intent.net.export_inference` by name
    (every shape is checked, a missing or unknown tensor is a ValueError); `kernel`: the conv
    kernel size; `dilations`: one per residual block. With `mean` and `std` (D,), `step`
    takes raw features and standardises them first, `(x - mean) * (1 / std)` in float64 and
    then float32, exactly as the numpy path does. Unlike the rest of this module, non-finite
    features are not refused: they propagate to the outputs as in the numpy kernel (the
    daemon's bounds map non-finite outputs to the conservative values). One stream holds
    one sequence's state; `step` allocates nothing but its result (none with `out`). With
    `half`, the convolution weights are rounded to float16 (nearest even, as numpy's
    `astype(float16)`; a weight beyond 65504 is a ValueError) and, on a CPU with F16C, held
    as halves: half the bytes per step, the same outputs as float32 weights of those values.
    """

    def __init__(
        self,
        weights: dict[str, npt.NDArray[np.float32]],
        kernel: int,
        dilations: list[int],
        mean: ArrayLike | None = None,
        std: ArrayLike | None = None,
        half: bool = False,
    ) -> None: ...
    def step(self, x: ArrayLike, out: F32 | None = None) -> F32:
        """x (D,) -> float32 (13,): operator logits [0:5], target logits [5:7], unit Guide
        direction [7:10], magnitude [10], speed scale [11], safety margin [12]. With `out`
        (writable contiguous float32 (13,)) the result is written there and `out` returned."""
    def reset(self) -> None:
        """Back to the state before the first step (zero history)."""
    @property
    def steps(self) -> int:
        """Steps since construction or the last reset."""
    @property
    def dim(self) -> int:
        """Input features D."""
    @property
    def receptive_field(self) -> int:
        """1 + 2 (kernel - 1) sum(dilations) steps."""
    @property
    def half(self) -> bool:
        """Whether the convolution weights are rounded to float16."""
    @property
    def weight_bytes(self) -> int:
        """Bytes of weight matrices one step reads."""

def fit_contact(
    robot: Robot,
    link: Link,
    Q: ArrayLike,
    TAU_EXT: ArrayLike,
    f_max: float = 150.0,
    reg: float = 1e-6,
    grid: int = 21,
    weights: list[float] | None = None,
) -> FitResult: ...
def isolate_contact(
    robot: Robot,
    Q: ArrayLike,
    TAU_EXT: ArrayLike,
    start: Link = 0,
    f_max: float = 150.0,
    reg: float = 1e-6,
    grid: int = 21,
    margin: float = 0.1,
    min_gain: float = 0.0,
    weights: list[float] | None = None,
) -> IsolationResult: ...
def lowpass_first_order(X: F64, alpha: float) -> F64:
    """First-order low-pass along the rows of X (N, n): y <- y + alpha (x_k - y) per column
    from y = x_0 (the same bits as the recurrence in numpy)."""
