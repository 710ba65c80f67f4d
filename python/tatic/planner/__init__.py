"""The disassembly task planner (Sec. IV-E): the runtime's view of the task, pure numpy.

API (used by the dataset generator, the feature pipeline and the daemon alike):

    from tatic.planner import Task, plan, PlannerParams
    task = Task.from_json(text_or_dict)        # the `tatic.task/1` message (schema below)
    st = plan(task, PlannerParams(), hand=p)   # PlannerState for the current history H
    st.candidates      (2,) component indices of the two candidate next targets g0, g1
    st.goals           (2, 3) their positions (world, m)
    st.admissible      (2,) bool: chi_i(z, H) of Eq. 23 (not yet removed, prerequisites in H,
                       still fastened to nothing that is itself pending)
    st.costs           (2,) composite costs C_i >= 0 from geometry (distance + reorientation)
    st.pi, st.ambiguity, st.query_raw   softmin preference, U (Eq. 24), raw q~ (Eq. 25)
    st.preferred       argmax pi over the admissible candidates (-1 when |K| = 0)
    st.target          nominal motion target (3,): the preferred goal, or the neutral waypoint
                       between the candidates while the planner has not committed (q~ = 1)
    st.target_yaw      gripper yaw at that target (rad)
    task.after(k)      the task with component k appended to H (Switch commits, Sec. IV-F)

`tatic.task/1` (JSON, world frame, SI units)::

    {"schema": "tatic.task/1",
     "components": [{"name": "fan", "position": [x, y, z], "yaw": 0.3}, ...],
     "relations": {"connected": [[i, j], ...],       # fastened pairs (undirected)
                   "prerequisite": [[a, b], ...]},   # a must be removed before b
     "goals": [i0, i1],                               # the two candidate next targets
     "hw": {"centre": [x, y, z], "radius": R, "pole": [0, 0, 1]},   # O_hw, R_hw, n_hw
     "history": [k, ...],                             # H: removed components, in order
     "current": k}                                    # where the hand is (last of H if omitted)

The query monitor over these states (Eq. 23-25, with smoothing) is `tatic.monitor`.
"""

from tatic.planner.planner import PlannerParams, PlannerState, plan
from tatic.planner.task import TASK_SCHEMA, Component, Task

__all__ = ["TASK_SCHEMA", "Component", "PlannerParams", "PlannerState", "Task", "plan"]
