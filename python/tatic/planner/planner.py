"""Admissibility, composite costs and the nominal target for the two candidate next targets.

Admissibility chi_i(z, H) (Eq. 23) follows from the task's relations and history:
a candidate is admissible when it is not yet in H, every prerequisite (a, k) has a in H, and it
is held by at most one remaining fastened neighbour (a part fastened on two or more sides to
parts still in place cannot be lifted out). Composite costs come from geometry: travel distance
from the hand, gripper reorientation (mod pi: a parallel gripper is symmetric under a half
turn) and one unit of unfastening effort per remaining fastened neighbour.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tatic import monitor
from tatic.planner.task import Task

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PlannerParams:
    w_distance: float = 1.0  # cost per metre of travel
    w_reorientation: float = 0.15  # cost per radian of gripper yaw change
    w_fastener: float = 0.05  # cost per remaining fastened neighbour
    temperature: float = 0.1  # softmin temperature (cost units)
    tau_u: float = 0.9  # query threshold on U (Eq. 25)

    def monitor_params(self) -> monitor.MonitorParams:
        return monitor.MonitorParams(temperature=self.temperature, tau_u=self.tau_u)


@dataclass(frozen=True)
class PlannerState:
    candidates: tuple[int, int]
    goals: Array  # (2,3)
    admissible: NDArray[np.bool_]  # (2,)
    costs: Array  # (2,)
    pi: Array  # (2,)
    ambiguity: float
    query_raw: int
    preferred: int  # argmax pi over K; -1 when K is empty
    target: Array  # (3,) nominal motion target
    target_yaw: float

    @property
    def committed(self) -> bool:
        """The planner has one next target (and the nominal path goes to it)."""
        return self.query_raw == 0


def wrap_half_turn(a: float | Array) -> Array:
    """Angle difference modulo pi, in [-pi/2, pi/2)."""
    return (np.asarray(a) + np.pi / 2) % np.pi - np.pi / 2


def remaining_neighbours(task: Task, k: int) -> int:
    removed = set(task.history)
    return sum(1 for a, b in task.connected
               if (a == k and b not in removed) or (b == k and a not in removed))


def admissible(task: Task, k: int) -> bool:
    removed = set(task.history)
    if k in removed:
        return False
    if any(b == k and a not in removed for a, b in task.prerequisite):
        return False
    return remaining_neighbours(task, k) <= 1


def hand_pose(task: Task, hand: Array | None, hand_yaw: float | None) -> tuple[Array, float]:
    pos, yaw = task.positions(), task.yaws()
    k = task.hand_component
    p = np.asarray(hand, float) if hand is not None else (pos[k] if k is not None
                                                           else pos.mean(axis=0))
    y = float(hand_yaw) if hand_yaw is not None else (float(yaw[k]) if k is not None else 0.0)
    return p, y


def costs(task: Task, params: PlannerParams, hand: Array | None = None,
          hand_yaw: float | None = None) -> Array:
    """Composite cost C_i of each candidate (>= 0)."""
    p, y = hand_pose(task, hand, hand_yaw)
    pos, yaw = task.positions(), task.yaws()
    out = np.empty(2)
    for i, g in enumerate(task.goals):
        d = float(np.linalg.norm((pos[g] - p)[:2]))
        r = float(abs(wrap_half_turn(yaw[g] - y)))
        out[i] = (params.w_distance * d + params.w_reorientation * r
                  + params.w_fastener * remaining_neighbours(task, g))
    return out


def plan(task: Task, params: PlannerParams | None = None, hand: Array | None = None,
         hand_yaw: float | None = None) -> PlannerState:
    """Everything the planner says about the next target, for the task's current H."""
    params = params or PlannerParams()
    chi = np.array([admissible(task, g) for g in task.goals])
    c = costs(task, params, hand, hand_yaw)
    out = monitor.evaluate(chi, c, params.monitor_params())
    goals = task.positions()[list(task.goals)]
    yaws = task.yaws()[list(task.goals)]
    p, y = hand_pose(task, hand, hand_yaw)
    if chi.any():
        pref = int(np.argmax(out.pi))
    else:
        pref = -1
    if pref < 0:
        target, t_yaw = p.copy(), y  # logically inconsistent: hold where the hand is
    elif out.q_raw == 1:
        # Not committed: head for a neutral waypoint between the candidates, keep the grasp
        # yaw, and let the person (or a query) decide.
        target, t_yaw = goals.mean(axis=0), y
    else:
        target, t_yaw = goals[pref].copy(), float(yaws[pref])
    return PlannerState(candidates=task.goals, goals=goals, admissible=chi, costs=c,
                        pi=out.pi, ambiguity=out.u, query_raw=out.q_raw, preferred=pref,
                        target=target, target_yaw=t_yaw)
