"""One simulated person: the dataset generator and `tatic sim`'s scenario path push alike.

Each path makes N pushes per operator with the code it really runs (the dataset's
`Human.plan` along a planned reference; `tatic sim`'s `ScenarioHuman` starting a correction on
a live MuJoCo arm and stepping its push), and the first 200 ms of each, before any robot
reaction, are compared with two-sample KS tests at alpha = 0.001: the peak force, the rise
(time to half of that peak), the touched link, the aim (applied vs. intended direction) and,
where the intent does not depend on the layout, the direction relative to the motion.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.stats import ks_2samp

from tatic.sim.config import load_config
from tatic.sim.dataset import _worker_state, make_trajectory, trajectory_kinds
from tatic.sim.human import Context, canonical_frames
from tatic.sim.robot.executor import Executor, ExecutorConfig
from tatic.sim.robot.human import ScenarioHuman
from tatic.sim.robot.scenario import Correction, load_scenario
from tatic.sim.scene import READY_Q

N = 500
LAYOUTS = 10
AIM_AT = 10  # sample at which the applied direction is compared
WINDOW = 200  # samples of the push compared (200 ms at 1 kHz), before any robot reaction
ALPHA = 1e-3
CFG = load_config()


def _stats(force: np.ndarray, applied: np.ndarray, intended: np.ndarray, e1: np.ndarray,
           link: int) -> tuple[float, ...]:
    fn = np.linalg.norm(force[:WINDOW], axis=1)
    peak = float(fn.max())
    rise = float(np.argmax(fn >= 0.5 * peak)) * 1e-3
    u = applied / np.linalg.norm(applied)
    return peak, rise, float(link), float(u @ intended), float(u @ -e1)


@pytest.fixture(scope="module")
def paths() -> dict[str, dict[str, np.ndarray]]:
    scene, human = _worker_state(CFG, "id")
    kinds = trajectory_kinds(CFG, "id")
    stride = CFG.dataset.semantic_stride
    # A Switch needs an undecided planner; the other operators are drawn at a committed one,
    # as the scenario path's are.
    # Several layouts: where O_hw sits decides which links are ever near or far in one.
    trajs: dict[str, list] = {"ambiguous": [], "clear": []}
    for kind, lst in trajs.items():
        for t in [i for i, k in enumerate(kinds) if k == kind][:LAYOUTS]:
            lay, ref = make_trajectory(CFG, scene, "id", t)
            lst.append((lay, ref, canonical_frames(ref, stride)))
    dt = CFG.robot.timestep
    sc = load_scenario()
    d = mujoco.MjData(scene.model)
    d.qpos[:7] = READY_Q
    mujoco.mj_kinematics(scene.model, d)
    ex = Executor(scene, READY_Q, dt, ExecutorConfig())
    ex.v_ref = np.array([0.0, 0.12, 0.0])  # moving along +y
    out: dict[str, dict[str, np.ndarray]] = {}
    for op in ("guide", "yield", "slow", "stop", "switch"):
        ds, sim = [], []
        layouts = trajs["ambiguous" if op == "switch" else "clear"]
        for i in range(N):
            lay, ref, frames = layouts[i % len(layouts)]
            rng = np.random.default_rng([7, i])
            ctx = Context(near=op == "yield", late=bool(i % 2), far_band=0.12)
            plan = human.plan(op, ref, lay, frames, stride, rng,
                              target=i % 2 if op == "switch" else None, context=ctx)
            # The aim is read at the onset (sample AIM_AT): later, an opposing push follows the
            # reference's turning frame, which this static scenario arm does not have.
            ds.append(_stats(plan.force, plan.force[AIM_AT], plan.direction,
                             plan.frame_onset[:, 0], plan.link))
            h = ScenarioHuman(scene, sc, dt, seed=i, human=CFG.human)
            h.E = h.frame.update(ex.v_ref)
            corr = Correction(op, target="battery" if op == "switch" else "")
            act = h._start(0, corr, 0.0, d, ex)
            f = np.array([h._push_force(act, k * dt, ex) for k in range(WINDOW)])
            ds_e1 = h.E[:, 0]
            sim.append(_stats(f, f[AIM_AT], np.asarray(act.log["direction"]), ds_e1,
                              act.log["link"]))
        out[op] = {"dataset": np.array(ds), "sim": np.array(sim)}
    return out


@pytest.mark.parametrize("op", ["guide", "yield", "slow", "stop", "switch"])
def test_first_200ms_of_a_push_match_between_dataset_and_closed_loop(paths, op):
    ds, sim = paths[op]["dataset"], paths[op]["sim"]
    names = ["peak force", "rise", "link", "aim (cos applied vs intended)",
             "cos to -e1 (motion)"]
    # The Yield's link is the one skirting O_hw, and Yield / Switch directions follow the
    # layout's O_hw and goals: those two depend on the geometry, not on the person.
    cols = [0, 1, 3] + ([2] if op not in ("yield",) else []) + (
        [4] if op in ("guide", "slow", "stop") else [])
    for c in cols:
        p = ks_2samp(ds[:, c], sim[:, c]).pvalue
        assert p > ALPHA, (op, names[c], p, ds[:, c].mean(), sim[:, c].mean())


def test_the_two_paths_are_not_trivially_identical(paths):
    # The statistics must vary between pushes (else the KS tests compare constants) and differ
    # between operators in the way the tables say: a Stop is firmer and more abrupt than a
    # Slow on average, in both paths.
    for path in ("dataset", "sim"):
        slow, stop = paths["slow"][path], paths["stop"][path]
        assert slow[:, 0].std() > 1.0 and stop[:, 0].std() > 1.0
        assert stop[:, 0].mean() > slow[:, 0].mean() + 3.0
        assert stop[:, 1].mean() < slow[:, 1].mean()


def _max_goal_cos(d: np.ndarray, origin: np.ndarray, goals: np.ndarray, flat: bool) -> float:
    out = -1.0
    for g in goals:
        r = np.asarray(g, float) - origin
        v = np.array(d, float)
        if flat:
            r[2] = v[2] = 0.0
        out = max(out, float(v @ r / (np.linalg.norm(v) * np.linalg.norm(r))))
    return out


def test_the_closed_loop_person_sees_an_undecided_arm_as_the_dataset_person_does():
    # While the arm heads for the neutral waypoint between two parts, a Guide does not lead
    # toward either of them (from the tool) and a Yield's horizontal direction keeps away from
    # both rays (from the hand): that push would mean a Switch. The dataset's person knows the
    # layout's candidates; the closed-loop person reads them off the arm's path, as people
    # do. The same pushes at an arm heading for one part are not so constrained.
    scene, _ = _worker_state(CFG, "id")
    dt = CFG.robot.timestep
    sc = load_scenario()
    d = mujoco.MjData(scene.model)
    d.qpos[:7] = READY_Q
    mujoco.mj_kinematics(scene.model, d)
    parts = {c["name"]: np.asarray(c["position"], float) for c in sc.task["components"]}
    cands = np.stack([parts["fan"], parts["ram_module"]])
    ex = Executor(scene, READY_Q, dt, ExecutorConfig())
    ex.v_ref = np.array([0.0, 0.12, 0.0])
    ex.x_ref = np.array(d.site_xpos[scene.tcp_site], float)
    ex.segment = 0
    end = cands.mean(axis=0) + np.array([0.0, 0.0, 0.15])
    ex.first_path[0] = np.linspace(ex.x_ref, end, 20)
    bound = {"guide": CFG.human.guide.max_goal_cos, "yield": CFG.human.yield_.max_goal_cos}
    for op in ("guide", "yield"):
        over = {}
        for goal in (-1, 1):  # NEUTRAL (undecided), then heading for one part
            ex.goal = goal
            n_over = 0
            for i in range(200):
                h = ScenarioHuman(scene, sc, dt, seed=i, human=CFG.human)
                h.E = h.frame.update(ex.v_ref)
                act = h._start(0, Correction(op), 0.0, d, ex)
                dirn = np.asarray(act.log["direction"])
                if op == "guide":
                    c = _max_goal_cos(dirn, ex.x_ref, cands, flat=False)
                else:
                    c = _max_goal_cos(dirn, h._centre(d, act.log["link"]), cands, flat=True)
                n_over += c > bound[op] + 1e-9
            over[goal] = n_over / 200
        assert over[-1] <= 0.03, (op, over)
        assert over[1] >= 0.05, (op, over)
