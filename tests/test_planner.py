"""The runtime planner: admissibility from relations and H, costs from geometry, targets."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tatic.errors import TaticError
from tatic.planner import PlannerParams, Task, plan


def _task(**over: object) -> dict:
    t = {
        "schema": "tatic.task/1",
        "components": [
            {"name": "start", "position": [0.40, 0.00, 0.0], "yaw": 0.0},
            {"name": "left", "position": [0.60, 0.15, 0.0], "yaw": 0.0},
            {"name": "right", "position": [0.60, -0.15, 0.0], "yaw": 0.0},
            {"name": "cover", "position": [0.70, 0.30, 0.0], "yaw": 0.0},
            {"name": "clip", "position": [0.30, 0.30, 0.0], "yaw": 0.0},
        ],
        "relations": {"connected": [], "prerequisite": [[0, 1], [0, 2]]},
        "goals": [1, 2],
        "hw": {"centre": [0.5, 0.4, 0.0], "radius": 0.2, "pole": [0, 0, 1]},
        "history": [0],
    }
    t.update(over)
    return t


def test_symmetric_candidates_are_ambiguous_and_head_for_the_midpoint() -> None:
    st = plan(Task.from_json(_task()))
    assert st.admissible.tolist() == [True, True]
    assert st.costs[0] == pytest.approx(st.costs[1])
    assert st.ambiguity == pytest.approx(1.0) and st.query_raw == 1
    np.testing.assert_allclose(st.target, [0.60, 0.0, 0.0])  # neutral waypoint


def test_prerequisite_and_fasteners_block_a_candidate() -> None:
    # The cover (3) must come off before the left part: only the right one is admissible.
    t = _task(relations={"connected": [], "prerequisite": [[0, 1], [0, 2], [3, 1]]})
    st = plan(Task.from_json(t))
    assert st.admissible.tolist() == [False, True]
    assert st.query_raw == 0 and st.preferred == 1
    np.testing.assert_allclose(st.target, [0.60, -0.15, 0.0])
    # Once the cover is in H the left part is free again.
    st2 = plan(Task.from_json({**t, "history": [3, 0]}))
    assert st2.admissible.tolist() == [True, True]
    # Held on two sides by parts still in place: blocked; one side: admissible, costlier.
    two = _task(relations={"connected": [[2, 3], [2, 4]], "prerequisite": []})
    assert plan(Task.from_json(two)).admissible.tolist() == [True, False]
    one = _task(relations={"connected": [[2, 3]], "prerequisite": []})
    st3 = plan(Task.from_json(one))
    assert st3.admissible.tolist() == [True, True]
    assert st3.costs[1] - st3.costs[0] == pytest.approx(PlannerParams().w_fastener)


def test_costs_follow_distance_and_reorientation() -> None:
    comps = _task()["components"]
    comps[2] = {"name": "right", "position": [0.80, -0.15, 0.0], "yaw": 0.0}
    st = plan(Task.from_json(_task(components=comps)))
    assert st.costs[1] > st.costs[0] + 0.15 and st.query_raw == 0 and st.preferred == 0
    # A half turn of the gripper costs nothing (parallel gripper), a quarter turn does.
    comps = _task()["components"]
    comps[1] = {**comps[1], "yaw": np.pi}
    assert plan(Task.from_json(_task(components=comps))).query_raw == 1
    comps[1] = {**comps[1], "yaw": np.pi / 2}
    st = plan(Task.from_json(_task(components=comps)))
    assert st.costs[0] - st.costs[1] == pytest.approx(PlannerParams().w_reorientation * np.pi / 2)


def test_removed_candidates_and_inconsistent_state() -> None:
    st = plan(Task.from_json(_task(history=[0, 1, 2])))
    assert st.admissible.tolist() == [False, False]
    assert st.query_raw == 1 and st.preferred == -1  # |K| = 0: ask


def test_switch_commit_extends_history_and_round_trips() -> None:
    t = Task.from_json(_task())
    t2 = t.after(1)
    assert t2.history == (0, 1) and t2.current == 1
    assert Task.from_json(t2.to_json()) == t2
    assert json.loads(t2.to_json())["schema"] == "tatic.task/1"


@pytest.mark.parametrize("bad, needle", [
    ({"schema": "x"}, "schema"),
    ({"goals": [1, 1]}, "goals"),
    ({"goals": [1, 9]}, "goals"),
    ({"history": [7]}, "history"),
    ({"hw": {"centre": [0, 0, 0], "radius": -1}}, "radius"),
    ({"relations": {"prerequisite": [[0]]}}, "prerequisite"),
])
def test_bad_tasks_are_one_clear_error(bad: dict, needle: str) -> None:
    with pytest.raises(TaticError) as exc:
        Task.from_json(_task(**bad))
    assert needle in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(TaticError):
        Task.from_json("{not json")
