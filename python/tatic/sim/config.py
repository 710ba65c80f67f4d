"""Every knob of the simulated arm, the simulated human and the dataset generator.

The shipped `configs/dataset.toml` mirrors these defaults one for one (a test checks it), so the
TOML file is the documentation and the dataclasses are the type checking.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tatic import config as tconfig
from tatic.errors import TaticError

Vec7 = tuple[float, float, float, float, float, float, float]
Range = tuple[float, float]

from tatic.taxonomy import OPERATORS  # noqa: F401  (re-exported for sim modules)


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
    centre: tuple[float, float] = (0.50, 0.0)  # layout centre on the table, robot base frame
    components: int = 6
    component_spread: tuple[float, float] = (0.22, 0.30)  # half extents of the component grid
    id_translation: float = 0.06  # m, max |shift| of the whole layout (ID)
    id_yaw_deg: float = 15.0  # max |yaw| of the whole layout (ID)
    ood_translation: Range = (0.09, 0.15)  # |shift| outside the ID range
    ood_yaw_deg: Range = (22.0, 40.0)  # |yaw| outside the ID range
    id_object_yaw_deg: Range = (-45.0, 45.0)
    ood_object_yaw_deg: Range = (45.0, 80.0)  # new orientations, either sign
    hw_radius: Range = (0.18, 0.26)  # R_hw, m
    hw_clearance: Range = (-0.05, 0.07)  # nominal path's closest distance outside R_hw, m

    def validate(self, where: str) -> None:
        for name in ("ood_translation", "ood_yaw_deg", "hw_radius", "hw_clearance",
                     "id_object_yaw_deg", "ood_object_yaw_deg"):
            _check_range(where, name, getattr(self, name))
        if self.components < 3:
            raise TaticError(f"config: {where}.components must be >= 3")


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
class OperatorForce:
    """Force-magnitude range (N, before person strength) and contact duration range (s)."""

    force: Range = (8.0, 25.0)
    duration: Range = (0.6, 1.6)


@dataclass(frozen=True)
class HumanConfig:
    persons: int = 8
    person_seed: int = 2024
    links: tuple[int, ...] = (3, 4, 5, 6, 7)  # 1-based panda_linkN the human may touch
    contact_duration: Range = (0.53, 1.98)  # hard bounds on every contact (paper Sec. V-A)
    operator_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)  # guide..switch
    # "balanced": each trajectory's episodes cycle through the operators (shuffled), so class
    # balance holds exactly per split; "random": i.i.d. draws with operator_weights.
    assignment: str = "balanced"
    guide: OperatorForce = field(default_factory=lambda: OperatorForce((8.0, 28.0), (0.6, 1.9)))
    yield_: OperatorForce = field(default_factory=lambda: OperatorForce((10.0, 26.0), (0.6, 1.6)))
    slow: OperatorForce = field(default_factory=lambda: OperatorForce((5.0, 17.0), (1.0, 1.98)))
    stop: OperatorForce = field(default_factory=lambda: OperatorForce((13.0, 32.0), (0.53, 1.3)))
    switch: OperatorForce = field(default_factory=lambda: OperatorForce((8.0, 22.0), (0.6, 1.5)))
    speed_scale: Range = (0.2, 0.8)  # alpha_min, alpha_max for Slow
    # Guide corrections also happen where the arm skirts the human's space (people steer it
    # around themselves), so position alone does not tell Guide from Yield.
    guide_near_boundary: float = 0.5
    direction_noise_deg: float = 12.0  # intent direction vs. applied direction (per episode)
    switch_other_prob: float = 0.9  # Switch targets the goal the robot is NOT heading to

    def validate(self, where: str) -> None:
        if len(self.operator_weights) != 5 or min(self.operator_weights) < 0:
            raise TaticError(f"config: {where}.operator_weights must be 5 values >= 0")
        if sum(self.operator_weights) <= 0:
            raise TaticError(f"config: {where}.operator_weights must not all be 0")
        if self.assignment not in ("balanced", "random"):
            raise TaticError(f"config: {where}.assignment must be 'balanced' or 'random'")
        if not self.links or any(not 1 <= k <= 7 for k in self.links):
            raise TaticError(f"config: {where}.links must be link numbers in 1..7")
        if self.persons < 1:
            raise TaticError(f"config: {where}.persons must be >= 1")
        _check_range(where, "contact_duration", self.contact_duration, 0.05)
        _check_range(where, "speed_scale", self.speed_scale, 0.0)

    def operator_force(self, op: str) -> OperatorForce:
        return getattr(self, "yield_" if op == "yield" else op)


@dataclass(frozen=True)
class PlannerConfig:
    p_ambiguous_switch: float = 0.7  # P(|K|=2 and U >= tau_U | Switch)
    p_ambiguous_other: float = 0.25  # P(|K|=2 and U >= tau_U | other operators)
    p_single_admissible: float = 0.5  # among unambiguous contexts: |K| = 1 (vs. clear costs)
    tau_u: float = 0.9  # query threshold on normalised entropy (Eq. 17)
    softmin_temperature: float = 0.1


@dataclass(frozen=True)
class DatasetConfig:
    seed: int = 0
    id_trajectories: int = 100
    ood_trajectories: int = 50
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
class GeneratorConfig:
    robot: RobotConfig = field(default_factory=RobotConfig)
    mismatch: MismatchConfig = field(default_factory=MismatchConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    layout: LayoutConfig = field(default_factory=LayoutConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    human: HumanConfig = field(default_factory=HumanConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    dataset: DatasetConfig = field(default_factory=DatasetConfig)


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


def load_config(path: str | Path | None = None) -> GeneratorConfig:
    """Shipped defaults, then the user's file on top (a partial file is fine)."""
    data = tconfig.load_toml(default_config_path())
    if path is not None:
        data = tconfig.merge(data, tconfig.load_toml(path))
    return tconfig.from_dict(GeneratorConfig, _rename_yield(data))


def config_to_dict(cfg: GeneratorConfig) -> dict[str, Any]:
    d = tconfig.to_dict(cfg)
    d["human"]["yield"] = d["human"].pop("yield_")
    return d
