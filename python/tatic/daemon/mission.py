"""The disassembly mission the daemon runs: planner state, nominal segments, Switch commits.

The robot visits components one after another (a supportive subtask at each, e.g. a hand-over,
modelled as a dwell). After each removal the two candidate next targets are the two best
remaining components by the planner's admissibility and composite cost (tatic.planner). When
the planner is not committed (raw query q~ = 1: two admissible candidates of similar cost), the
nominal segment heads to the neutral waypoint between them at a reduced speed; a Switch then
commits one (Eq. 33: H grows, motion replanned). If nobody chooses before the neutral waypoint
is reached, the planner's preferred candidate is taken.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from tatic.adapt.config import AdaptConfig
from tatic.adapt.path import Path, arc_path
from tatic.features.online import TaskContext
from tatic.planner import PlannerParams, PlannerState, Task, plan
from tatic.planner.planner import admissible, costs

Array = NDArray[np.float64]
NEUTRAL = -1


def choose_goals(task: Task, params: PlannerParams, hand: Array) -> Task | None:
    """The task with its two candidate next targets: the best remaining by (admissible, cost).

    None when nothing is left to remove."""
    removed = set(task.history)
    left = [k for k in range(len(task.components)) if k not in removed]
    if not left:
        return None
    if len(left) == 1:
        # One part left: pair it with a removed one, which is inadmissible (|K| = 1).
        other = next(k for k in range(len(task.components)) if k != left[0])
        return replace(task, goals=(left[0], other))
    score = []
    for k in left:
        other = next(j for j in left if j != k)
        c = float(costs(replace(task, goals=(k, other)), params, hand)[0])
        score.append((not admissible(task, k), c, k))
    score.sort()
    return replace(task, goals=(score[0][2], score[1][2]))


class Mission:
    def __init__(self, task: Task, params: PlannerParams, cfg: AdaptConfig,
                 dwell_s: float, first_goals_given: bool = True) -> None:
        self.task = task
        self.params = params
        self.cfg = cfg
        self.dwell_s = dwell_s
        self._use_given = first_goals_given
        self.segment = 0
        self.path: Path | None = None
        self.state: PlannerState | None = None
        self.phase = "idle"  # idle -> moving -> dwell -> moving ... -> done
        self.dwell_until = 0.0
        self.switched = False  # this segment's goal was set by a Switch (already in H)
        self.quat = np.array([0.0, 1.0, 0.0, 0.0])
        self.log: list[dict[str, object]] = []

    def hover(self, p: Array) -> Array:
        return np.asarray(p, float) + np.array([0.0, 0.0, self.cfg.hover_height])

    def context(self) -> TaskContext | None:
        st, t = self.state, self.task
        if st is None:
            return None
        return TaskContext(hw_centre=np.asarray(t.hw_centre, float), hw_radius=t.hw_radius,
                           hw_pole=np.asarray(t.hw_pole, float), goals=st.goals,
                           admissible=st.admissible, costs=st.costs)

    def _segment(self, x_now: Array, target: Array, goal: int) -> Path:
        self.segment += 1
        p1 = self.hover(target)
        self.path = arc_path(self.segment, x_now, p1, self.quat, goal, self.cfg)
        self.phase = "moving"
        return self.path

    def next_segment(self, x_now: Array, stamp: float) -> tuple[Path, float] | None:
        """Plan the next subtask from where the hand is; None when the mission is done."""
        if self._use_given:
            t: Task | None = self.task
            self._use_given = False
        else:
            t = choose_goals(self.task, self.params, x_now)
        if t is None:
            self.phase = "done"
            self.path = None
            return None
        self.task = t
        st = plan(t, self.params, hand=x_now)
        self.state = st
        self.switched = False
        if st.preferred < 0:
            self.phase = "done"
            self.path = None
            return None
        if st.query_raw == 1:
            path = self._segment(x_now, st.target, NEUTRAL)
            speed = self.cfg.ambiguous_speed
        else:
            path = self._segment(x_now, st.goals[st.preferred], st.candidates[st.preferred])
            speed = 1.0
        self.log.append({"stamp": stamp, "segment": self.segment, "goal": path.goal,
                         "candidates": list(st.candidates), "ambiguity": st.ambiguity,
                         "query": st.query_raw, "history": list(t.history)})
        return path, speed

    def switch(self, k: int, x_now: Array, stamp: float) -> Path | None:
        """Eq. 33: commit candidate k, append it to H, replan from the current reference."""
        st = self.state
        if st is None or self.phase != "moving" or not st.admissible[k]:
            return None
        comp = int(st.candidates[k])
        self.task = self.task.after(comp)
        self.switched = True
        self.log.append({"stamp": stamp, "switch": k, "goal": comp})
        path = self._segment(x_now, st.goals[k], comp)
        return path

    def on_state(self, segment: int, sigma: float, x_ref: Array,
                 stamp: float) -> tuple[Path, float] | None:
        """Advance on arrival; returns a new segment (and its base speed) when one starts."""
        if self.phase == "moving" and self.path is not None:
            if segment == self.path.segment and sigma >= 0.999:
                goal = self.path.goal
                if goal == NEUTRAL and self.state is not None:
                    # Nobody chose: take the planner's preferred candidate from here.
                    st = self.state
                    comp = int(st.candidates[st.preferred])
                    self.task = self.task.after(comp)
                    self.switched = True
                    return self._segment(x_ref, st.goals[st.preferred], comp), 1.0
                if not self.switched:
                    self.task = self.task.after(goal)
                self.phase = "dwell"
                self.dwell_until = stamp + self.dwell_s
            return None
        if self.phase == "dwell" and stamp >= self.dwell_until:
            return self.next_segment(x_ref, stamp)
        return None
