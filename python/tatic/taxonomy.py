"""The operator vocabulary every layer shares (Eq. 10 and Sec. IV-B of the paper).

Index order is part of the data and model contracts: datasets store `op_index`, the model's
operator head emits logits in this order, and intent events name operators by these strings.
"""

from __future__ import annotations

from dataclasses import dataclass

OPERATORS: tuple[str, ...] = ("guide", "yield", "slow", "stop", "switch")
N_OPERATORS = len(OPERATORS)
N_TARGETS = 2  # the planner offers two candidate next targets (Sec. IV-E)

GUIDE, YIELD, SLOW, STOP, SWITCH = range(N_OPERATORS)


@dataclass(frozen=True)
class ParamDomain:
    """A continuous operator parameter: which operator owns it and the interval it lives in."""

    name: str
    operator: str
    low: float
    high: float

    def clip(self, x: float) -> float:
        if x != x:  # NaN: the lower bound is the conservative end of every domain here
            return self.low
        return min(max(x, self.low), self.high)


# Normalised domains (Sec. IV-B). Physical scaling (m_max, r_min/r_max, alpha_min/max) is a
# deployment setting of the adaptation layer, not of the model.
MAGNITUDE = ParamDomain("magnitude", "guide", 0.0, 1.0)
SAFETY_MARGIN = ParamDomain("safety_margin", "yield", 0.0, 1.0)
SPEED_SCALE = ParamDomain("speed_scale", "slow", 0.0, 1.0)
PARAMS: tuple[ParamDomain, ...] = (MAGNITUDE, SAFETY_MARGIN, SPEED_SCALE)


def operator_index(name: str) -> int:
    """Index of an operator name; a clear ValueError for anything else."""
    try:
        return OPERATORS.index(name)
    except ValueError:
        raise ValueError(f"unknown operator {name!r}; expected one of {', '.join(OPERATORS)}")\
            from None
