"""Deployment bounds of the adaptation layer (Sec. IV-F): every knob, with its default.

The model's outputs are normalised (taxonomy.ParamDomain); these are the physical limits they
are mapped into. Whatever the model emits, no command leaves these bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

from tatic.errors import TaticError


@dataclass(frozen=True)
class AdaptConfig:
    # Guide, Eq. 26-30
    m_max: float = 0.08  # m: displacement of a full-magnitude Guide (Eq. 27)
    deadband: float = 0.002  # m: increments below this are held back (epsilon)
    beta: float = 5.0  # 1/m: horizon H* = min(beta |dx_sem|, 1 - sigma_r) in path phase (Eq. 29)
    min_horizon: float = 0.08  # path phase: a tiny push still bends a visible stretch
    # Yield, Eq. 31: r_bar = r_min + r_hat (r_max - r_min)
    r_min: float = 0.04  # m
    r_max: float = 0.14  # m
    yield_margin: float = 0.05  # m: the path is laid this far outside the inflated zone (the
    # hand around the TCP must fit too, so the robot-side CBF does not have to fight the path)
    yield_keep_s: float = 10.0  # s: a Yield's zone is dropped at the first new segment that
    # starts this long after the commit (inf: kept to the end of the task). Kept for good, a
    # zone over the task's own components held the hand off its goals for the rest of the
    # task, and the planner then decided from where the hand was held (the demo's Switch)
    yield_lead: float = 0.06  # path phase over which the detour blends in from "now"
    yield_max_step: float = 0.01  # m: detour change between neighbouring waypoints, at most
    base_clearance: float = 0.25  # m: a detour keeps the hand this far (horizontally) from the
    # robot's base axis (the world z axis through the base), going over the zone if it must
    # Slow, Eq. 32
    alpha_min: float = 0.2
    alpha_max: float = 1.0
    slow_tau: float = 0.25  # s: first-order low-pass on the clipped scale
    # Nominal motion between targets
    hover_height: float = 0.14  # m above a component
    arch_height: float = 0.05  # m extra lift mid-path
    mean_speed: float = 0.09  # m/s along the path: the min-jerk peak (1.9x) stays inside the
    # speeds the benchmark's trajectories reach where the person pushes (tests/test_task_speed.py)
    min_motion_s: float = 3.0
    waypoints: int = 101
    ambiguous_speed: float = 0.6  # speed scale while heading to the neutral waypoint

    def validate(self, where: str) -> None:
        w = where or "adapt"
        if not (self.m_max > 0 and self.deadband >= 0 and self.beta > 0):
            raise TaticError(f"config: [{w}] m_max and beta must be > 0, deadband >= 0")
        if not 0 <= self.r_min <= self.r_max:
            raise TaticError(f"config: [{w}] need 0 <= r_min <= r_max")
        if not 0 < self.alpha_min <= self.alpha_max <= 1.0:
            raise TaticError(f"config: [{w}] need 0 < alpha_min <= alpha_max <= 1")
        if not self.yield_keep_s >= 0:
            raise TaticError(f"config: [{w}] yield_keep_s must be >= 0 (inf: for good)")
        if self.slow_tau < 0 or self.waypoints < 5:
            raise TaticError(f"config: [{w}] slow_tau must be >= 0 and waypoints >= 5")
