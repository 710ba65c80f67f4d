"""The query bit q[t] of the context block, from the runtime's query monitor (`tatic.monitor`).

Eq. 23-25 and the smoothing / hysteresis live in `tatic.monitor`; this adapter maps the feature
spec's `QueryParams` onto it, so the card records the monitor settings the model was trained
with.
"""

from __future__ import annotations

from numpy.typing import ArrayLike

from tatic import monitor
from tatic.features.spec import QueryParams


def monitor_params(p: QueryParams) -> monitor.MonitorParams:
    return monitor.MonitorParams(temperature=p.softmin_temperature, tau_u=p.tau_u,
                                 smoothing=p.smoothing, on=p.on, off=p.off)


def raw_query(admissible: ArrayLike, costs: ArrayLike, params: QueryParams) -> int:
    """Eq. 25: 1 when no candidate is admissible, 0 when one is, U >= tau_U when both are."""
    return monitor.evaluate(admissible, costs, monitor_params(params)).q_raw


class QueryMonitor(monitor.QueryMonitor):
    """`tatic.monitor.QueryMonitor` configured from a feature spec's QueryParams."""

    def __init__(self, params: QueryParams | None = None) -> None:
        super().__init__(monitor_params(params or QueryParams()))
