"""The feature spec: which features, in which order, at which rate (Eq. 15-17).

A model is trained on one spec and its card stores it; `load()` refuses a model whose card
spec differs from what the runtime would compute. Names are stable: they are the columns of
cached feature files and of the card.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from tatic.errors import TaticError
from tatic.features import accumulate
from tatic.features.canonical import CanonicalParams

N_LINKS = 7
REPRESENTATIONS = ("canonical", "world")
PAPER_BLOCKS = ("kin", "ws", "alg", "ctx", "loc")  # Eq. 17
# Beyond the paper, opt-in: "post", the estimator's link posterior (the richer localization
# the issue allows; zeros without an isolated contact); "acc", running statistics of the push
# since its detected onset (tatic.features.accumulate), computed from the stateless blocks,
# so it always comes last; "rise", the push's rise before its detection (tatic_core's `rise`:
# how long the residual had been above a fraction of its value at the detection; an abrupt
# Stop rises in tens of ms, a gradual Slow in a hundred or more).
STATELESS_BLOCKS = PAPER_BLOCKS + ("post", "rise")
# What the shipped model reads and `tatic train` trains by default: the paper's blocks and the
# rise (docs/results.md, eleventh session: +0.03 on fresh seeds, most of it Slow vs Stop).
DEFAULT_BLOCKS = PAPER_BLOCKS + ("rise",)
BLOCKS = STATELESS_BLOCKS + ("acc",)


@dataclass(frozen=True)
class QueryParams:
    """Query monitor settings (tatic.monitor, Sec. IV-E, Eq. 23-25) the features use."""

    softmin_temperature: float = 0.1  # the planner's softmin over composite costs
    tau_u: float = 0.9  # raw query when U >= tau_u (Eq. 25)
    smoothing: float = 0.3  # EMA gain per semantic step on the raw bit (tatic.monitor's)
    on: float = 0.7  # hysteresis: switch on above this smoothed value ...
    off: float = 0.3  # ... and off below this one


def _block_names(representation: str, n_links: int) -> dict[str, tuple[str, ...]]:
    if representation == "canonical":
        kin: tuple[str, ...] = ("v_mag", "f_loc_x", "f_loc_y", "f_loc_z", "f_norm")
    else:
        # World frame: the force direction in world axes, plus the absolute pose and heading
        # that the canonical frame removes (Table III's "world" representation).
        kin = ("v_mag", "f_w_x", "f_w_y", "f_w_z", "f_norm", "p_ee_x", "p_ee_y", "p_ee_z",
               "v_hat_x", "v_hat_y", "v_hat_z")
    return {
        "kin": kin,
        "ws": ("d_hw",),
        "alg": ("a_esc", "a_0", "a_1", "delta_a"),
        "ctx": ("q",),
        "loc": tuple(f"link_{j}" for j in range(n_links)) + ("s",),
        "post": tuple(f"post_{j}" for j in range(n_links)),
        "rise": ("rise_s",),
        "acc": accumulate.names(representation),
    }


@dataclass(frozen=True)
class FeatureSpec:
    """Everything that decides the feature vector x[t] and the window X[t] (Eq. 8)."""

    representation: str = "canonical"
    blocks: tuple[str, ...] = DEFAULT_BLOCKS  # "acc", "post" opt-in; PAPER_BLOCKS: Eq. 17
    semantic_stride: int = 20  # 1 kHz samples per semantic step (one force-fit window): 50 Hz
    window: int = 253  # T: the TCN receptive field (2 convs x k=3 x dilations 1..32), 5.06 s
    n_links: int = N_LINKS
    f_min: float = 1.0  # N: below this the force direction is undefined and reads as zeros
    release_steps: int = 10  # semantic steps without detection that end a contact episode
    canonical: CanonicalParams = field(default_factory=CanonicalParams)
    query: QueryParams = field(default_factory=QueryParams)

    def __post_init__(self) -> None:
        if self.representation not in REPRESENTATIONS:
            raise TaticError(f"feature spec: representation must be one of "
                             f"{', '.join(REPRESENTATIONS)}, not {self.representation!r}")
        bad = [b for b in self.blocks if b not in BLOCKS]
        if bad or not self.blocks:
            raise TaticError(f"feature spec: unknown blocks {bad}; known: {', '.join(BLOCKS)}")

    @property
    def all_names(self) -> tuple[str, ...]:
        """Every feature of this representation, in block order (what the pipeline computes)."""
        b = _block_names(self.representation, self.n_links)
        return tuple(n for blk in BLOCKS for n in b[blk])

    @property
    def base_names(self) -> tuple[str, ...]:
        """The stateless blocks' features (Eq. 17 and post), the input of the acc block."""
        b = _block_names(self.representation, self.n_links)
        return tuple(n for blk in STATELESS_BLOCKS for n in b[blk])

    @property
    def names(self) -> tuple[str, ...]:
        """The model's input columns: the selected blocks, in canonical block order."""
        b = _block_names(self.representation, self.n_links)
        return tuple(n for blk in BLOCKS if blk in self.blocks for n in b[blk])

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def columns(self) -> list[int]:
        """Indices of `names` within `all_names`."""
        full = self.all_names
        return [full.index(n) for n in self.names]

    @property
    def loc_columns(self) -> list[int]:
        """Indices (within `names`) of the localization subvector [j, s] and, when selected, the
        link posterior (dropped out jointly)."""
        return [i for i, n in enumerate(self.names)
                if n.startswith(("link_", "post_")) or n == "s"]

    def with_(self, **changes: Any) -> FeatureSpec:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["blocks"] = list(self.blocks)
        d["names"] = list(self.names)
        d["dim"] = self.dim
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> FeatureSpec:
        try:
            spec = FeatureSpec(
                representation=d["representation"], blocks=tuple(d["blocks"]),
                semantic_stride=int(d["semantic_stride"]), window=int(d["window"]),
                n_links=int(d["n_links"]), f_min=float(d["f_min"]),
                release_steps=int(d["release_steps"]),
                canonical=CanonicalParams(**d["canonical"]), query=QueryParams(**d["query"]))
        except (KeyError, TypeError) as exc:
            raise TaticError(f"feature spec in model card is malformed: {exc}") from None
        if "names" in d and list(d["names"]) != list(spec.names):
            raise TaticError("feature spec in model card lists different feature names than "
                             "this tatic computes; retrain the model with this version")
        return spec
