"""The task planner's view at contact time: admissible candidates, costs, ambiguity, query.

Implements Sec. IV-E (Eq. 15-18) for a sampled symbolic state. The context is drawn after the
operator, with P(ambiguous | Switch) > P(ambiguous | other): people redirect a robot mostly
when its next goal is open, and that dependency is what makes q[t] an informative feature.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tatic.sim.config import PlannerConfig


@dataclass(frozen=True)
class PlannerContext:
    admissible: tuple[bool, bool]
    costs: tuple[float, float]
    pi: tuple[float, float]
    ambiguity: float  # U in [0, 1]
    query: int  # raw q~ of Eq. 18
    committed: int  # candidate the nominal path goes to


def entropy_u(pi: np.ndarray) -> float:
    p = np.clip(pi, 1e-12, 1.0)
    return float(-(p * np.log(p)).sum() / np.log(2.0))


def softmin(costs: np.ndarray, admissible: np.ndarray, temperature: float) -> np.ndarray:
    w = np.where(admissible, np.exp(-(costs - costs.min()) / temperature), 0.0)
    return w / w.sum()


def sample_context(cfg: PlannerConfig, operator: str, committed: int,
                   rng: np.random.Generator) -> PlannerContext:
    p_amb = cfg.p_ambiguous_switch if operator == "switch" else cfg.p_ambiguous_other
    other = 1 - committed
    costs = np.zeros(2)
    base = rng.uniform(0.3, 1.0)
    admissible = np.array([True, True])
    if rng.uniform() < p_amb:
        # Near-equal costs: the committed goal is only slightly cheaper.
        gap = rng.uniform(0.0, 0.06)
    elif rng.uniform() < cfg.p_single_admissible:
        admissible[other] = False
        gap = rng.uniform(0.0, 0.5)
    else:
        gap = rng.uniform(0.18, 0.5)
    costs[committed] = base
    costs[other] = base + gap
    pi = softmin(costs, admissible, cfg.softmin_temperature)
    n_adm = int(admissible.sum())
    u = entropy_u(pi) if n_adm == 2 else 0.0
    query = 1 if n_adm == 0 else (0 if n_adm == 1 else int(u >= cfg.tau_u))
    return PlannerContext(admissible=(bool(admissible[0]), bool(admissible[1])),
                          costs=(float(costs[0]), float(costs[1])),
                          pi=(float(pi[0]), float(pi[1])), ambiguity=u, query=query,
                          committed=committed)
