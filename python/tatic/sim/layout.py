"""Desktop-disassembly layouts: a task for the runtime planner, and the human's space beside it.

A layout is a template drawn in its own frame (the part the hand is above, two candidate parts
ahead of it on either side, distractor parts around), then moved as a whole by a proper rigid
motion (translation and yaw; never a reflection, which would flip the canonical frame's lateral
axis). The planner state (admissibility, costs, ambiguity) is *read back* from
`tatic.planner` on the drawn task; a trajectory's wanted state (ambiguous / one candidate
blocked / clear preference) is met by redrawing the layout, never by writing costs in.
OOD layouts use a whole-layout yaw far outside ID (90-270 deg), their own translations and a
new arrangement of the parts, so world-frame directions do not carry over.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from tatic.errors import TaticError
from tatic.planner import Component, PlannerParams, PlannerState, Task, plan
from tatic.sim.config import LayoutConfig

Array = NDArray[np.float64]

COMPONENT_NAMES = ("side_panel_screw", "fan", "ram_module", "gpu", "drive_bay", "psu",
                   "cable_clip", "heatsink", "battery", "front_bezel", "card_reader", "latch")
KINDS = ("ambiguous", "single", "clear")


@dataclass(frozen=True)
class Layout:
    translation: Array  # (2,) of the whole layout
    yaw: float  # rad, of the whole layout about its centre
    centre: Array  # (3,) world, after the transform
    components: Array  # (K,3) world positions on the table (z = 0)
    component_yaw: Array  # (K,) world yaw of each component (object orientation)
    names: tuple[str, ...]
    start: int  # component the hand starts above (the last entry of H)
    candidates: tuple[int, int]  # the planner's two candidate next targets (g0, g1)
    committed: int  # the planner's preferred candidate (argmax pi), 0 or 1
    hw_centre: Array  # O_hw (3,)
    hw_radius: float  # R_hw
    hw_pole: Array  # n_hw (3,)
    task: Task  # the tatic.task/1 view, what the daemon would receive
    state: PlannerState  # tatic.planner.plan(task)
    kind: str  # the planner state this trajectory was drawn for (one of KINDS)
    path_target: int  # candidate the nominal path heads for; -1: the neutral waypoint
    target: Array  # (3,) nominal motion target on the table
    target_yaw: float

    def goals(self) -> Array:
        return self.components[list(self.candidates)]


def _rot2(yaw: float) -> Array:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def sample_transform(cfg: LayoutConfig, split: str, rng: np.random.Generator
                     ) -> tuple[Array, float]:
    ang = rng.uniform(-np.pi, np.pi)
    if split in ("id", "persons", "train"):
        r = cfg.id_translation * np.sqrt(rng.uniform())
        yaw = np.deg2rad(rng.uniform(-cfg.id_yaw_deg, cfg.id_yaw_deg))
    elif split == "ood":
        r = rng.uniform(*cfg.ood_translation)
        yaw = np.deg2rad(rng.uniform(*cfg.ood_yaw_deg))
    else:
        raise TaticError(f"unknown split '{split}' (use id, ood, persons or train)")
    yaw = float((yaw + np.pi) % (2 * np.pi) - np.pi)
    return np.array([r * np.cos(ang), r * np.sin(ang)]), yaw


def sample_layout(cfg: LayoutConfig, params: PlannerParams, split: str, kind: str,
                  rng: np.random.Generator) -> Layout:
    if kind not in KINDS:
        raise TaticError(f"unknown planner state kind '{kind}'")
    for _ in range(2000):
        lay = _try_layout(cfg, params, split, kind, rng)
        if lay is not None:
            return lay
    raise TaticError(f"could not draw a reachable '{kind}' layout; check [layout]")


def _template(cfg: LayoutConfig, split: str, rng: np.random.Generator) -> Array | None:
    ood = split == "ood"
    so = cfg.ood_start_offset if ood else cfg.start_offset
    gf = cfg.ood_goal_forward if ood else cfg.goal_forward
    gl = cfg.ood_goal_lateral if ood else cfg.goal_lateral
    k = cfg.components
    pts = np.empty((k, 2))
    pts[0] = rng.uniform(*so), rng.uniform(-cfg.start_lateral, cfg.start_lateral)
    pts[1] = rng.uniform(*gf), rng.uniform(*gl)
    pts[2] = rng.uniform(*gf), -rng.uniform(*gl)
    # Drawn only when enabled, so that v3's draws (goal_same_side = 0) are unchanged.
    if cfg.goal_same_side > 0.0 and rng.uniform() < cfg.goal_same_side:
        pts[2, 1] = -pts[2, 1]  # both on one side; min_separation is checked below
    for i in range(3, k):
        for _ in range(50):
            p = rng.uniform(-1.0, 1.0, 2) * np.asarray(cfg.component_spread)
            if np.min(np.linalg.norm(pts[:i] - p, axis=1)) >= cfg.min_separation:
                pts[i] = p
                break
        else:
            return None
    pair = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(k)
    if pair.min() < cfg.min_separation:
        return None
    return pts


def _relations(kind: str, order: Array, k: int, rng: np.random.Generator
               ) -> tuple[list[tuple[int, int]], list[tuple[int, int]], list[int]]:
    """Connectivity, prerequisites and history for the template's roles (0 start, 1-2 goals,
    3.. distractors), mapped through `order` to component indices."""
    start, ga, gb = int(order[0]), int(order[1]), int(order[2])
    dis = [int(x) for x in order[3:]]
    history = []
    if dis and rng.uniform() < 0.5:
        history.append(dis.pop(int(rng.integers(len(dis)))))
    history.append(start)
    pre = [(start, ga), (start, gb)]
    con: list[tuple[int, int]] = []
    # One fastened neighbour still in place only adds effort; it does not block.
    for g in (ga, gb):
        if dis and rng.uniform() < 0.5:
            con.append((g, dis[int(rng.integers(len(dis)))]))
    if kind == "single" and dis:
        blocked = ga if rng.uniform() < 0.5 else gb
        if rng.uniform() < 0.5 or len(dis) < 2:
            pre.append((dis[int(rng.integers(len(dis)))], blocked))  # a part on top of it
        else:
            a, b = rng.choice(len(dis), 2, replace=False)  # held on two sides
            con = [c for c in con if blocked not in c]
            con += [(blocked, dis[int(a)]), (blocked, dis[int(b)])]
    return con, pre, history


def _try_layout(cfg: LayoutConfig, params: PlannerParams, split: str, kind: str,
                rng: np.random.Generator) -> Layout | None:
    local = _template(cfg, split, rng)
    if local is None:
        return None
    trans, yaw = sample_transform(cfg, split, rng)
    centre = np.asarray(cfg.centre) + trans
    world_xy = centre + local @ _rot2(yaw).T
    dist = np.linalg.norm(world_xy, axis=1)
    if np.any(dist < cfg.reach[0]) or np.any(dist > cfg.reach[1]):
        return None
    k = cfg.components
    rng_yaw = cfg.ood_object_yaw_deg if split == "ood" else cfg.id_object_yaw_deg
    obj_yaw = np.deg2rad(rng.uniform(*rng_yaw, k)) + yaw
    # Component indices carry no role: shuffle which index is the start and the goals.
    order = rng.permutation(k)  # order[role] = component index
    comps = np.zeros((k, 3))
    yaws = np.zeros(k)
    comps[order, :2] = world_xy
    yaws[order] = obj_yaw
    con, pre, hist = _relations(kind, order, k, rng)
    goals = (int(order[1]), int(order[2])) if rng.uniform() < 0.5 else (int(order[2]),
                                                                         int(order[1]))
    names = COMPONENT_NAMES[:k] if k <= len(COMPONENT_NAMES) else tuple(
        f"part{i}" for i in range(k))
    task = Task(components=tuple(Component(names[i], tuple(float(x) for x in comps[i]),
                                           float(yaws[i])) for i in range(k)),
                goals=goals, hw_centre=(0.0, 0.0, 0.0), hw_radius=0.2,
                connected=tuple(con), prerequisite=tuple(pre), history=tuple(hist),
                current=int(order[0]))
    st = plan(task, params)
    n_adm = int(st.admissible.sum())
    if kind == "ambiguous" and not (n_adm == 2 and st.query_raw == 1):
        return None
    if kind == "clear" and not (n_adm == 2 and st.query_raw == 0):
        return None
    if kind == "single" and n_adm != 1:
        return None
    path_target = -1 if st.query_raw == 1 else st.preferred
    return Layout(
        translation=trans, yaw=yaw, centre=np.array([centre[0], centre[1], 0.0]),
        components=comps, component_yaw=yaws, names=names, start=int(order[0]),
        candidates=goals, committed=max(st.preferred, 0), hw_centre=np.zeros(3),
        hw_radius=0.2, hw_pole=np.array([0.0, 0.0, 1.0]), task=task, state=st, kind=kind,
        path_target=path_target, target=st.target, target_yaw=st.target_yaw,
    )


def place_operation_space(lay: Layout, path: Array, cfg: LayoutConfig,
                          rng: np.random.Generator) -> Layout:
    """Put O_hw on the table genuinely beside the nominal path: at a random phase along it, on
    a random side, a random horizontal offset away; R_hw is then set so the hand path's closest
    approach is R_hw + clearance (the arm skirts the human's space, where Yield happens)."""
    n = path.shape[0]
    i = int(np.clip(round(rng.uniform(*cfg.hw_along) * (n - 1)), 1, n - 2))
    t = path[i + 1, :2] - path[i - 1, :2]
    t = t / max(float(np.linalg.norm(t)), 1e-9)
    side = float(rng.choice([-1.0, 1.0]))
    normal = side * np.array([-t[1], t[0]])
    o = np.array([*(path[i, :2] + rng.uniform(*cfg.hw_offset) * normal), 0.0])
    # The arm's links pass above the hand: measure the approach at the wrist, not the TCP.
    wrist = path + np.array([0.0, 0.0, cfg.hw_arm_height])
    closest = float(np.min(np.linalg.norm(wrist - o, axis=1)))
    radius = max(closest - float(rng.uniform(*cfg.hw_clearance)), 0.05)
    task = replace(lay.task, hw_centre=tuple(float(x) for x in o), hw_radius=radius)
    return replace(lay, hw_centre=o, hw_radius=radius, task=task)
