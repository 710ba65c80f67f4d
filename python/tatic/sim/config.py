"""Every knob of the simulated arm, the simulated human and the dataset generator.

The shipped `configs/dataset.toml` mirrors these defaults one for one (a test checks it), so the
TOML file is the documentation and the dataclasses are the type checking.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tatic import config as tconfig
from tatic.errors import TaticError
from tatic.taxonomy import OPERATORS  # re-exported: tatic.sim.config.OPERATORS stays importable

Vec7 = tuple[float, float, float, float, float, float, float]
Range = tuple[float, float]
__all__ = ["OPERATORS", "GeneratorConfig", "load_config", "config_to_dict"]


def _check_range(where: str, name: str, r: Range, lo: float | None = None) -> None:
    if r[0] > r[1]:
        raise TaticError(f"config: {where}.{name} must be [low, high] with low <= high")
    if lo is not None and r[0] < lo:
        raise TaticError(f"config: {where}.{name} must be >= {lo}")


def _check_len7(where: str, name: str, v: tuple[float, ...]) -> None:
    if len(v) != 7:
        raise TaticError(f"config: {where}.{name} must have 7 values (one per joint)")


@dataclass(frozen=True)
class RobotConfig:
    urdf: str = ""  # empty: the Panda that ships with tatic (same file tatic_core loads)
    timestep: float = 0.001
    # Joint impedance, softer than libfranka's example (600..50 Nm/rad) so a 10-30 N push on
    # the forearm moves the hand by centimetres, as a collaborative arm in compliant mode does.
    stiffness: Vec7 = (300.0, 300.0, 300.0, 300.0, 120.0, 80.0, 30.0)
    damping: Vec7 = (30.0, 30.0, 25.0, 25.0, 8.0, 5.0, 2.0)

    def validate(self, where: str) -> None:
        _check_len7(where, "stiffness", self.stiffness)
        _check_len7(where, "damping", self.damping)
        if not 1e-4 <= self.timestep <= 0.01:
            raise TaticError(f"config: {where}.timestep must be in [1e-4, 0.01] s")


@dataclass(frozen=True)
class MismatchConfig:
    """How the simulated arm differs from the model the estimator uses."""

    friction_scale: Range = (0.7, 1.3)  # per-joint factor on the model's viscous/coulomb
    mass_scale_std: float = 0.03  # relative, per link (CAD/identification error)
    com_offset_std: float = 0.003  # m, per link and axis
    armature: Vec7 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # kg m^2; rotor is behind the sensor
    payload_mass: float = 0.1  # kg at the hand, known to neither controller nor estimator
    payload_offset: tuple[float, float, float] = (0.0, 0.0, 0.08)  # hand frame
    seed: int = 11  # one physical robot: the same mismatch for every episode

    def validate(self, where: str) -> None:
        _check_range(where, "friction_scale", self.friction_scale, 0.0)
        _check_len7(where, "armature", self.armature)
        if self.payload_mass < 0 or self.mass_scale_std < 0 or self.com_offset_std < 0:
            raise TaticError(f"config: {where} masses and spreads must be >= 0")


@dataclass(frozen=True)
class SensorConfig:
    encoder_bits: int = 20  # counts per revolution = 2**bits, link-side absolute encoder
    encoder_noise_counts: float = 0.3  # white read noise before quantization (std, counts)
    velocity_cutoff_hz: float = 100.0  # robot firmware: backward difference + 1st-order LPF
    torque_noise_std: Vec7 = (0.07, 0.07, 0.07, 0.07, 0.04, 0.04, 0.04)  # Nm, white
    torque_bias_std: Vec7 = (0.10, 0.10, 0.10, 0.10, 0.05, 0.05, 0.05)  # Nm, per episode
    torque_drift_std: float = 0.02  # Nm, slow random walk amplitude over one episode

    def validate(self, where: str) -> None:
        _check_len7(where, "torque_noise_std", self.torque_noise_std)
        _check_len7(where, "torque_bias_std", self.torque_bias_std)
        if not 8 <= self.encoder_bits <= 32:
            raise TaticError(f"config: {where}.encoder_bits must be in [8, 32]")
        if self.velocity_cutoff_hz <= 0:
            raise TaticError(f"config: {where}.velocity_cutoff_hz must be > 0")


@dataclass(frozen=True)
class LayoutConfig:
    """A desktop-disassembly template (start part, two candidate parts ahead, distractors),
    drawn in its own frame and then moved as a whole by a proper rigid motion (no mirroring)."""

    centre: tuple[float, float] = (0.50, 0.0)  # layout centre on the table, robot base frame
    components: int = 6
    component_spread: tuple[float, float] = (0.20, 0.26)  # half extents for distractor parts
    start_offset: Range = (-0.20, -0.12)  # start part along the layout's x axis, m
    start_lateral: float = 0.04  # |y| jitter of the start part, m
    goal_forward: Range = (-0.02, 0.12)  # candidate parts along x, m
    goal_lateral: Range = (0.16, 0.26)  # |y| of each candidate, one on either side, m
    # Probability that both candidates lie on the same side (the second's side drawn as the
    # first's): then a committed segment heads toward both, as in a cell whose next parts sit
    # together. 0 in benchmark v3 (its candidates always flank the start's axis).
    goal_same_side: float = 0.0
    ood_start_offset: Range = (-0.16, -0.08)  # OOD: a new arrangement of the same task
    ood_goal_forward: Range = (0.0, 0.16)
    ood_goal_lateral: Range = (0.14, 0.26)
    min_separation: float = 0.08  # between any two parts, m
    id_translation: float = 0.05  # m, max |shift| of the whole layout (ID)
    id_yaw_deg: float = 15.0  # max |yaw| of the whole layout (ID)
    ood_translation: Range = (0.0, 0.10)  # |shift| (OOD)
    ood_yaw_deg: Range = (90.0, 270.0)  # whole-layout yaw, far outside the ID range
    id_object_yaw_deg: Range = (-45.0, 45.0)
    ood_object_yaw_deg: Range = (-90.0, 90.0)
    reach: Range = (0.30, 0.78)  # horizontal distance from the base the hand reaches, m
    hw_offset: Range = (0.07, 0.18)  # O_hw's horizontal distance beside the path, m
    hw_clearance: Range = (-0.04, 0.05)  # the hand path's closest approach outside R_hw, m
    hw_along: Range = (0.2, 0.8)  # where along the path O_hw sits (path phase)
    hw_arm_height: float = 0.12  # the approach is measured this far above the hand path, m
    # Fractions of trajectories per planner state; the state is realised by the layout and
    # then read back from the planner (tatic.planner), never written in directly.
    ambiguous_fraction: float = 0.5  # both candidates admissible, U >= tau_U: q~ = 1
    single_fraction: float = 0.5  # of the rest: one candidate blocked by H or fasteners

    def validate(self, where: str) -> None:
        for name in ("start_offset", "goal_forward", "goal_lateral", "ood_start_offset",
                     "ood_goal_forward", "ood_goal_lateral", "ood_translation", "ood_yaw_deg",
                     "id_object_yaw_deg", "ood_object_yaw_deg", "reach", "hw_offset",
                     "hw_clearance", "hw_along"):
            _check_range(where, name, getattr(self, name))
        if self.components < 4:
            raise TaticError(f"config: {where}.components must be >= 4")
        for name in ("ambiguous_fraction", "single_fraction", "goal_same_side"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise TaticError(f"config: {where}.{name} must be in [0, 1]")


@dataclass(frozen=True)
class TrajectoryConfig:
    hover_height: Range = (0.14, 0.26)  # above the table at start and goal, m
    arch_height: Range = (0.04, 0.12)  # extra lift mid-path, m
    mean_speed: Range = (0.10, 0.18)  # m/s along the path
    min_motion_s: float = 3.5  # a contact of up to 1.98 s must fit inside the motion
    pre_roll_s: float = 0.5  # at rest before the motion (estimator filters settle)
    post_roll_s: float = 0.4
    ik_waypoints: int = 101

    def validate(self, where: str) -> None:
        for name in ("hover_height", "arch_height", "mean_speed"):
            _check_range(where, name, getattr(self, name), 0.0)


@dataclass(frozen=True)
class OperatorProfile:
    """One row of the per-operator table: how a person with this intent pushes.

    `direction` names the intent geometry: "lateral" (a path-shaping push at an azimuth from
    the motion direction), "escape" (away from O_hw), "goal" (toward the chosen candidate) or
    "oppose" (against the motion). Ranges are [low, high], drawn uniformly.
    """

    direction: str = "lateral"
    force: Range = (8.0, 24.0)  # peak force before person strength, N
    duration: Range = (0.6, 1.8)  # s, before the person's pace
    rise: Range = (0.12, 0.40)  # s to peak, before the person's abruptness
    release: Range = (0.10, 0.35)  # s
    near_hw: float = 0.35  # P(the push happens where the arm skirts O_hw)
    onset: Range = (0.08, 0.75)  # where in the motion the push may start (phase of time)
    azimuth_deg: Range = (25.0, 140.0)  # |angle from e1| in the horizontal plane ("lateral")
    cone_deg: float = 15.0  # spread about the intended direction
    toward_goal: float = 0.0  # P(a "lateral" push aims roughly at a candidate goal instead)
    toward_goal_error_deg: float = 30.0
    forward_drop: Range = (0.0, 0.0)  # "goal": share of the goal direction's forward part dropped
    escape_blend: Range = (0.0, 0.3)  # "escape": weight of u_esc vs. straight sideways-away
    azimuth_spread_deg: float = 25.0  # "escape": spread of the sideways-away direction
    min_escape: float = 0.2  # "escape": least cosine of the push with u_esc
    # "away from O_hw" measured with u_esc in 3-D (Eq. 16), else with its horizontal part: the
    # escape push itself and the exclusivity checks of "guide" and "goal" pushes near O_hw.
    escape_3d: bool = False
    goal_from_tool: bool = False  # "goal": the goal ray from the tool (as a0, a1), else the hand
    # "goal": push along the goal ray in 3-D (down toward a goal on the table), else along its
    # horizontal part; elevation_deg then tilts about the ray itself.
    goal_3d: bool = False
    rise_level: float = 0.0  # share of the rise draw that follows the force level (0: independent)
    link_bias: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)  # x person preference, per link
    # "guide" (v3): a path-shaping push that the context tells apart from the other lateral
    # operators: never toward a candidate goal while the planner is undecided, never away
    # from O_hw while the arm skirts it.
    elevation_deg: Range = (0.0, 0.0)  # "guide", "goal": tilt of the push out of the horizontal
    max_goal_cos: float = 0.5  # "guide", undecided planner: most cosine with a goal ray
    max_escape_cos: float = 0.1  # "guide", near O_hw: most cosine with u_esc (Eq. 16)
    # v3: the lateral operators exclude each other by meaning: a "goal" push near O_hw keeps
    # d . u_esc <= max_escape_cos, an "escape" push at an undecided planner keeps its
    # horizontal cosine to both goal rays <= max_goal_cos.
    exclusive: bool = False

    def validate(self, where: str) -> None:
        if self.direction not in ("lateral", "guide", "escape", "goal", "oppose"):
            raise TaticError(f"config: {where}.direction must be lateral, guide, escape, goal "
                             f"or oppose, got {self.direction!r}")
        for name in ("force", "duration", "rise", "release", "onset", "azimuth_deg",
                     "forward_drop", "escape_blend"):
            _check_range(where, name, getattr(self, name), 0.0)
        for name in ("near_hw", "toward_goal", "rise_level"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise TaticError(f"config: {where}.{name} must be in [0, 1]")
        if self.onset[1] > 1.0:
            raise TaticError(f"config: {where}.onset must lie in [0, 1]")
        if min(self.link_bias) < 0:
            raise TaticError(f"config: {where}.link_bias must be >= 0")


def _op(**kw: Any) -> Any:
    return field(default_factory=lambda: OperatorProfile(**kw))


@dataclass(frozen=True)
class TraitConfig:
    """The distributions persons are drawn from (ID, OOD and new-persons casts alike)."""

    strength: Range = (0.75, 1.3)  # multiplies every force
    abruptness: Range = (0.7, 1.4)  # multiplies rise and release times
    pace: Range = (0.85, 1.15)  # multiplies durations
    tremor_amp: Range = (0.02, 0.07)  # relative to the force
    tremor_hz: Range = (7.0, 11.0)
    jitter_amp: Range = (0.04, 0.12)  # relative slow wander of the magnitude
    dir_jitter_deg: Range = (2.0, 7.0)  # slow wander of the direction
    aim_error_deg: Range = (5.0, 12.0)  # fixed per-episode error of the applied direction
    vertical_bias_std: float = 0.15  # habit of pushing slightly down or up
    link_concentration: float = 0.9  # Dirichlet concentration of link preferences
    tap_count: tuple[int, int] = (2, 3)  # taps to resume after a Stop hold
    tap_force: Range = (4.0, 10.0)  # N
    tap_length: Range = (0.06, 0.12)  # s per tap
    tap_gap: Range = (0.12, 0.25)  # s between taps

    def validate(self, where: str) -> None:
        for name in ("strength", "abruptness", "pace", "tremor_amp", "tremor_hz", "jitter_amp",
                     "dir_jitter_deg", "aim_error_deg", "tap_force", "tap_length", "tap_gap"):
            _check_range(where, name, getattr(self, name), 0.0)
        if not 1 <= self.tap_count[0] <= self.tap_count[1]:
            raise TaticError(f"config: {where}.tap_count must be [low, high] with 1 <= low")


@dataclass(frozen=True)
class HoldConfig:
    """The Stop hold the daemon would make, simulated in Stop episodes (recorded episodes do
    not adapt otherwise): the reference pauses after the push is released, the person taps,
    and motion resumes."""

    ramp_s: float = 0.25  # speed ramp down after release and back up on resume
    taps_after: Range = (0.6, 1.4)  # s from release to the first resume tap
    resume_after: Range = (0.2, 0.4)  # s from the last tap to the resume ramp
    latest_release: float = 0.85  # Stop pushes end before this phase of the motion

    def validate(self, where: str) -> None:
        _check_range(where, "taps_after", self.taps_after, 0.0)
        _check_range(where, "resume_after", self.resume_after, 0.0)
        if self.ramp_s <= 0:
            raise TaticError(f"config: {where}.ramp_s must be > 0")


@dataclass(frozen=True)
class ReactConfig:
    """How the person reacts, while pushing, to a robot that visibly does something else than
    what they meant: they push on, firmer, until it does or they give up.

    So far the one such reaction modelled is a Stop answered by slowing down: the arm slows
    (its reference speed falls below `slowed` of the fastest since the onset) yet does not hold,
    the person notices after `notice` s and ramps up to `gain` times the planned peak over
    `ramp` s (times their abruptness), pushing on for at most `patience` s more. They let go
    once the arm holds. A recorded (open-loop) episode shows no reaction while the push lasts,
    so nothing here acts in a dataset: the generator's episodes are the same with or without
    it. How much firmer, how soon and how long are the benchmark's assumptions, not measured
    on people; `enabled = false` gives the person who never reacts (sessions before 18 Dec).
    """

    enabled: bool = True
    slowed: float = 0.75  # |v_ref| below this share of the fastest since the onset
    notice: Range = (0.15, 0.30)  # s the slowing shows before the person reacts
    gain: Range = (1.3, 1.7)  # the firmer push's peak, times the planned one
    ramp: Range = (0.2, 0.4)  # s to that peak, before the person's abruptness
    patience: Range = (0.8, 1.5)  # s they go on pushing at most, from the reaction

    def validate(self, where: str) -> None:
        if not 0.0 < self.slowed < 1.0:
            raise TaticError(f"config: {where}.slowed must be in (0, 1)")
        for name in ("notice", "ramp", "patience"):
            _check_range(where, name, getattr(self, name), 0.0)
        _check_range(where, "gain", self.gain, 1.0)


@dataclass(frozen=True)
class HumanConfig:
    persons: int = 8
    person_seed: int = 2024  # the cast of ID and OOD
    new_person_seed: int = 5151  # the cast of the persons split: same traits, other people
    links: tuple[int, ...] = (3, 4, 5, 6, 7)  # 1-based panda_linkN the human may touch
    contact_duration: Range = (0.53, 1.98)  # hard bounds on every contact (paper Sec. V-A)
    speed_scale: Range = (0.2, 0.8)  # alpha_min, alpha_max for Slow
    near_hw_band: float = 0.06  # |d_hw| of the contact point counted as "near O_hw", m
    surface_spread_deg: float = 30.0  # where on a primitive the hand lands vs. straight on
    traits: TraitConfig = field(default_factory=TraitConfig)
    hold: HoldConfig = field(default_factory=HoldConfig)
    react: ReactConfig = field(default_factory=ReactConfig)
    # v3's per-operator table (the v2 table is the profile configs/profiles/v2.toml).
    guide: OperatorProfile = _op(direction="guide", near_hw=0.3, toward_goal=0.1,
                                 azimuth_deg=(20.0, 110.0), elevation_deg=(-50.0, 40.0),
                                 max_goal_cos=0.25, max_escape_cos=-0.1, escape_3d=True,
                                 goal_from_tool=True)
    yield_: OperatorProfile = _op(direction="escape", near_hw=1.0, cone_deg=15.0,
                                  min_escape=0.2, escape_blend=(0.0, 0.35), escape_3d=True,
                                  azimuth_spread_deg=35.0,
                                  exclusive=True, max_goal_cos=0.35)
    slow: OperatorProfile = _op(direction="oppose", force=(6.0, 17.0), duration=(0.9, 1.98),
                                rise=(0.14, 0.5), rise_level=0.8, release=(0.15, 0.45),
                                near_hw=0.3,
                                cone_deg=18.0, link_bias=(1.0, 1.0, 1.2, 1.2, 1.2))
    stop: OperatorProfile = _op(direction="oppose", force=(11.0, 28.0), duration=(0.53, 1.5),
                                rise=(0.06, 0.28), rise_level=0.8, release=(0.06, 0.28),
                                near_hw=0.45,
                                cone_deg=18.0, onset=(0.08, 0.6),
                                link_bias=(0.8, 0.8, 1.2, 1.3, 1.4))
    switch: OperatorProfile = _op(direction="goal", near_hw=0.3,
                                  forward_drop=(0.3, 0.9), elevation_deg=(-15.0, 25.0),
                                  cone_deg=6.0, goal_from_tool=True,
                                  escape_3d=True,
                                  exclusive=True, max_escape_cos=0.1)

    def validate(self, where: str) -> None:
        if not self.links or any(not 1 <= k <= 7 for k in self.links):
            raise TaticError(f"config: {where}.links must be link numbers in 1..7")
        if self.persons < 1:
            raise TaticError(f"config: {where}.persons must be >= 1")
        _check_range(where, "contact_duration", self.contact_duration, 0.05)
        _check_range(where, "speed_scale", self.speed_scale, 0.0)
        for op in OPERATORS:
            if len(self.profile(op).link_bias) != len(self.links):
                raise TaticError(f"config: {where}.{op}.link_bias must have one value per "
                                 f"entry of {where}.links")

    def profile(self, op: str) -> OperatorProfile:
        return getattr(self, "yield_" if op == "yield" else op)


@dataclass(frozen=True)
class ContextConfig:
    """v3: the task context is drawn first, then the operator from P(operator | context).

    A context state is (near or far from O_hw) x (planner committed or undecided) x (early or
    late on the segment); `table` holds one row per (near, undecided) state over OPERATORS,
    and `late_weight` reweights a row late in the segment (then renormalised)."""

    enabled: bool = True  # false: v2's draw (operator quotas, then each operator's near_hw)
    near: float = 0.45  # P(the push happens where the arm skirts O_hw)
    late: float = 0.5  # P(the push starts in the late half of its onset range)
    far_committed: tuple[float, ...] = (0.40, 0.0, 0.30, 0.30, 0.0)
    far_undecided: tuple[float, ...] = (0.25, 0.0, 0.15, 0.15, 0.45)
    near_committed: tuple[float, ...] = (0.25, 0.45, 0.15, 0.15, 0.0)
    near_undecided: tuple[float, ...] = (0.15, 0.30, 0.10, 0.10, 0.35)
    late_weight: tuple[float, ...] = (0.9, 1.0, 1.0, 1.2, 1.0)
    far_band: float = 0.18  # a "far" push keeps the link this far outside O_hw, m

    def row(self, near: bool, undecided: bool, late: bool) -> tuple[float, ...]:
        r = np.asarray(getattr(self, f"{'near' if near else 'far'}_"
                                     f"{'undecided' if undecided else 'committed'}"), float)
        if late:
            r = r * np.asarray(self.late_weight, float)
        return tuple(float(x) for x in r / r.sum())

    def validate(self, where: str) -> None:
        for p in ("near", "late"):
            if not 0.0 <= getattr(self, p) <= 1.0:
                raise TaticError(f"config: {where}.{p} must be in [0, 1]")
        for name in ("far_committed", "far_undecided", "near_committed", "near_undecided",
                     "late_weight"):
            v = getattr(self, name)
            if len(v) != len(OPERATORS) or min(v) < 0 or sum(v) <= 0:
                raise TaticError(f"config: {where}.{name} needs {len(OPERATORS)} weights >= 0 "
                                 f"({', '.join(OPERATORS)})")
        for name in ("far_committed", "near_committed"):
            if getattr(self, name)[OPERATORS.index("switch")] > 0:
                raise TaticError(f"config: {where}.{name}: a Switch needs an undecided planner")
        for name in ("far_committed", "far_undecided"):
            if getattr(self, name)[OPERATORS.index("yield")] > 0:
                raise TaticError(f"config: {where}.{name}: a Yield needs the arm near O_hw")
        for near in (False, True):
            for und in (False, True):
                for late in (False, True):
                    r = self.row(near, und, late)
                    if sum(p >= 0.10 for p in r) < 3:
                        raise TaticError(f"config: {where}: every context state must admit "
                                         f"at least 3 operators with P >= 0.10 ({r})")


@dataclass(frozen=True)
class PlannerConfig:
    """The runtime planner's weights (tatic.planner.PlannerParams) and the query smoother."""

    w_distance: float = 1.0
    w_reorientation: float = 0.15
    w_fastener: float = 0.05
    softmin_temperature: float = 0.1
    tau_u: float = 0.9  # query threshold on normalised entropy (Eq. 25)

    def params(self) -> Any:
        from tatic.planner import PlannerParams

        return PlannerParams(w_distance=self.w_distance, w_reorientation=self.w_reorientation,
                             w_fastener=self.w_fastener, temperature=self.softmin_temperature,
                             tau_u=self.tau_u)


@dataclass(frozen=True)
class DatasetConfig:
    seed: int = 0
    id_trajectories: int = 100
    ood_trajectories: int = 50
    persons_trajectories: int = 50  # the new-persons split
    train_trajectories: int = 2000  # the large training split (--split train), x episodes
    train_persons: int = 120  # the cast of the large training split (disjoint from the others)
    train_person_seed: int = 7777
    train_compact: bool = True  # training split: float32 signals, no truth state, gzip 6
    episodes_per_trajectory: int = 5
    split: tuple[float, float, float] = (0.70, 0.15, 0.15)  # train/val/test, trajectory-level
    compression: int = 4  # gzip level
    store_truth_state: bool = True  # true q, qd, joint torque (float32) next to the measured
    semantic_stride: int = 20  # samples per semantic step for canonical-frame ground truth

    def validate(self, where: str) -> None:
        if abs(sum(self.split) - 1.0) > 1e-6 or min(self.split) < 0:
            raise TaticError(f"config: {where}.split must be 3 fractions summing to 1")
        if self.episodes_per_trajectory < 1:
            raise TaticError(f"config: {where}.episodes_per_trajectory must be >= 1")
        if not 0 <= self.compression <= 9:
            raise TaticError(f"config: {where}.compression must be a gzip level 0..9")


@dataclass(frozen=True)
class ReactionConfig:
    """Whether the robot reacts while the person pushes, and through what (`[reaction]`).

    robot = "none": benchmark v3's recording, the nominal reference whatever the push (the
    daemon's job is left to the reader). robot = "daemon": the arm is `tatic sim`'s and it
    answers as deployed, through the daemon's code (estimator, engine, commit and revise
    rules, adaptation, mission; `tatic.sim.reacting`), driven by an engine that sees only
    what the robot measures, never the label; the person pushes on or lets go by what it
    did. Only "daemon" is part of a dataset's fingerprint (config_to_dict)."""

    robot: str = "none"
    engine: str = "rule"  # the daemon's engine: "rule" or "model" (never the truth)
    model: str = ""  # engine "model": a model directory; "" the shipped one
    daemon_config: str = ""  # a daemon TOML over the shipped defaults; "" none
    # When the person acts, as the fraction of the first segment's path the arm has covered
    # (the context's early / late onsets; the planner state and O_hw are the layout's).
    onset_early: tuple[float, float] = (0.15, 0.35)
    onset_late: tuple[float, float] = (0.45, 0.65)
    max_time_s: float = 25.0  # an episode whose correction never came ends here (dropped)
    tail_s: float = 0.3  # recorded after the arm has come to rest with the person done
    after_release_s: float = 4.0  # or this long after the push was let go, if sooner
    # Injected faults: this fraction of the episodes' commits is replaced by another
    # operator drawn uniformly (the robot reacts wrongly whatever the engine read), so that
    # the data hold people answering a wrong reaction at a known rate (the card says which).
    wrong_rate: float = 0.0
    # And this fraction reaches the robot late: the engine's commit (or the injected one) is
    # acted on `late_s` s after it was made (drawn per episode; at the release at the latest),
    # as a slow link or a busy controller would, so that the data hold a person pushing on
    # while the robot has not reacted yet. Drawn from a stream of its own: the rest of an
    # episode's draws are the same at any rate.
    late_rate: float = 0.0
    late_s: tuple[float, float] = (0.15, 0.5)

    def validate(self, where: str) -> None:
        if self.robot not in ("none", "daemon"):
            raise TaticError(f"config: {where}.robot must be \"none\" or \"daemon\"")
        if self.engine not in ("rule", "model"):
            raise TaticError(f"config: {where}.engine must be \"rule\" or \"model\"")
        for name in ("onset_early", "onset_late"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi < 1.0:
                raise TaticError(f"config: {where}.{name} must be [lo, hi] in [0, 1)")
        if not 0.0 <= self.wrong_rate <= 1.0:
            raise TaticError(f"config: {where}.wrong_rate must be in [0, 1]")
        if not 0.0 <= self.late_rate <= 1.0:
            raise TaticError(f"config: {where}.late_rate must be in [0, 1]")
        _check_range(where, "late_s", self.late_s, 0.0)
        if self.max_time_s <= 0 or self.tail_s < 0 or self.after_release_s <= 0:
            raise TaticError(f"config: {where}: max_time_s > 0, tail_s >= 0, "
                             "after_release_s > 0")


@dataclass(frozen=True)
class GeneratorConfig:
    robot: RobotConfig = field(default_factory=RobotConfig)
    mismatch: MismatchConfig = field(default_factory=MismatchConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    layout: LayoutConfig = field(default_factory=LayoutConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    human: HumanConfig = field(default_factory=HumanConfig)
    context: ContextConfig = field(default_factory=ContextConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    reaction: ReactionConfig = field(default_factory=ReactionConfig)


def default_config_path() -> Path:
    return Path(__file__).resolve().parent / "configs" / "dataset.toml"


def _rename_yield(d: dict[str, Any]) -> dict[str, Any]:
    # `yield` is a Python keyword; the TOML uses [human.yield], the dataclass `yield_`.
    out = dict(d)
    human = out.get("human")
    if isinstance(human, dict) and "yield" in human:
        human = dict(human)
        human["yield_"] = human.pop("yield")
        out["human"] = human
    return out


def profile_path(name: str) -> Path:
    return Path(__file__).resolve().parent / "configs" / "profiles" / f"{name}.toml"


def profiles() -> list[str]:
    return sorted(p.stem for p in profile_path("x").parent.glob("*.toml"))


def load_config(path: str | Path | None = None) -> GeneratorConfig:
    """Shipped defaults, then the user's file on top (a partial file is fine). A bare name
    such as "v2" names a shipped profile (tatic/sim/configs/profiles/NAME.toml)."""
    data = tconfig.load_toml(default_config_path())
    if path is not None:
        p = Path(path)
        if not p.exists() and p.suffix == "" and profile_path(str(path)).is_file():
            p = profile_path(str(path))
        data = tconfig.merge(data, tconfig.load_toml(p))
    return tconfig.from_dict(GeneratorConfig, _rename_yield(data))


# Keys added after benchmark v3 was frozen, with the value that reproduces v3: left out of a
# config's dict (and so of its fingerprint) at that value, so v3's configs keep their
# fingerprints (fd952833756e1157 for the shipped one).
_LATER_KEYS: dict[tuple[str, str], Any] = {("layout", "goal_same_side"): 0.0,
                                           ("reaction", "late_rate"): 0.0,
                                           ("reaction", "late_s"): [0.15, 0.5]}
# The person's reactions to the robot (ReactConfig) never act in a recorded episode, so they
# are no part of a dataset's fingerprint, whatever their values; config_to_dict keeps them
# (a closed-loop run records what its person did).
_CLOSED_LOOP_ONLY = (("human", "react"),)


def config_to_dict(cfg: GeneratorConfig, closed_loop: bool = True) -> dict[str, Any]:
    d = tconfig.to_dict(cfg)
    d["human"]["yield"] = d["human"].pop("yield_")
    for (section, key), v3 in _LATER_KEYS.items():
        if d.get(section, {}).get(key) == v3:
            del d[section][key]
    if not closed_loop:
        for section, key in _CLOSED_LOOP_ONLY:
            d.get(section, {}).pop(key, None)
    if cfg.reaction.robot == "none":
        # v3's recording: no robot reacts, and every fingerprint stays what it was.
        d.pop("reaction", None)
    return d
