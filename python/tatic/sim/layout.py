"""Desktop-disassembly layouts: components on the table, two candidate goals, the human's space.

A layout is drawn in its own frame, then the whole layout is translated and yawed. ID and OOD
differ only in that transform and in the components' orientations, so an OOD layout is the
same task "reconfigured" (paper Sec. V-A), not a different task.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tatic.errors import TaticError
from tatic.sim.config import LayoutConfig

Array = NDArray[np.float64]

COMPONENT_NAMES = ("side_panel_screw", "fan", "ram_module", "gpu", "drive_bay", "psu",
                   "cable_clip", "heatsink", "battery", "front_bezel", "card_reader", "latch")
REACH = (0.32, 0.76)  # horizontal distance from the base the hand reaches comfortably at 15 cm


@dataclass(frozen=True)
class Layout:
    translation: Array  # (2,) of the whole layout
    yaw: float  # rad, of the whole layout about its centre
    centre: Array  # (3,) world, after the transform
    components: Array  # (K,3) world positions on the table (z = 0)
    component_yaw: Array  # (K,) world yaw of each component (object orientation)
    names: tuple[str, ...]
    start: int  # component the hand starts above
    candidates: tuple[int, int]  # the planner's two candidate next targets (g0, g1)
    committed: int  # 0 or 1: which candidate the nominal path goes to
    hw_centre: Array  # O_hw (3,)
    hw_radius: float  # R_hw
    hw_pole: Array  # n_hw (3,)

    def goals(self) -> Array:
        return self.components[list(self.candidates)]


def _rot2(yaw: float) -> Array:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def sample_transform(cfg: LayoutConfig, split: str, rng: np.random.Generator) -> tuple[Array,
                                                                                      float]:
    ang = rng.uniform(-np.pi, np.pi)
    if split == "id":
        r = cfg.id_translation * np.sqrt(rng.uniform())
        yaw = np.deg2rad(rng.uniform(-cfg.id_yaw_deg, cfg.id_yaw_deg))
    elif split == "ood":
        r = rng.uniform(*cfg.ood_translation)
        yaw = np.deg2rad(rng.uniform(*cfg.ood_yaw_deg)) * rng.choice([-1.0, 1.0])
    else:
        raise TaticError(f"unknown split '{split}' (use id or ood)")
    return np.array([r * np.cos(ang), r * np.sin(ang)]), float(yaw)


def sample_layout(cfg: LayoutConfig, split: str, rng: np.random.Generator) -> Layout:
    for _ in range(200):
        lay = _try_layout(cfg, split, rng)
        if lay is not None:
            return lay
    raise TaticError("could not place a reachable layout; check [layout] centre and spread")


def _try_layout(cfg: LayoutConfig, split: str, rng: np.random.Generator) -> Layout | None:
    trans, yaw = sample_transform(cfg, split, rng)
    centre = np.asarray(cfg.centre) + trans
    k = cfg.components
    local = rng.uniform(-1.0, 1.0, (k, 2)) * np.asarray(cfg.component_spread)
    world_xy = centre + local @ _rot2(yaw).T
    dist = np.linalg.norm(world_xy, axis=1)
    if np.any(dist < REACH[0]) or np.any(dist > REACH[1]):
        return None
    pair = np.linalg.norm(world_xy[:, None] - world_xy[None], axis=2) + np.eye(k)
    if pair.min() < 0.08:
        return None
    rng_yaw = cfg.id_object_yaw_deg if split == "id" else cfg.ood_object_yaw_deg
    obj_yaw = np.deg2rad(rng.uniform(*rng_yaw, k))
    if split == "ood":
        obj_yaw *= rng.choice([-1.0, 1.0], k)
    obj_yaw = obj_yaw + yaw
    start = int(rng.integers(k))
    others = [i for i in range(k) if i != start]
    rng.shuffle(others)
    cand = None
    for a in others:
        for b in others:
            if a < b and pair[start, a] > 0.25 and pair[start, b] > 0.2 and pair[a, b] > 0.15:
                cand = (a, b)
                break
        if cand:
            break
    if cand is None:
        return None
    if rng.uniform() < 0.5:
        cand = (cand[1], cand[0])
    committed = int(rng.integers(2))
    if pair[start, cand[committed]] < 0.25:
        committed = 1 - committed
    comps = np.column_stack([world_xy, np.zeros(k)])
    return Layout(
        translation=trans, yaw=yaw, centre=np.array([centre[0], centre[1], 0.0]),
        components=comps, component_yaw=obj_yaw, names=COMPONENT_NAMES[:k], start=start,
        candidates=cand, committed=committed,
        hw_centre=np.zeros(3), hw_radius=float(rng.uniform(*cfg.hw_radius)),
        hw_pole=np.array([0.0, 0.0, 1.0]),
    )


def place_operation_space(lay: Layout, path: Array, clearance: float) -> Layout:
    """Put O_hw on the table beside the nominal path, on the side away from the robot base,
    so the path's closest approach is R_hw + clearance: the arm skirts the human's space,
    which is where Yield corrections happen."""
    a, b = path[0, :2], path[-1, :2]
    mid = 0.5 * (a + b)
    t = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    n = np.array([-t[1], t[0]])
    if np.dot(n, mid) < 0:
        n = -n
    want = lay.hw_radius + clearance

    def closest(delta: float) -> float:
        o = np.array([*(mid + delta * n), 0.0])
        return float(np.min(np.linalg.norm(path - o, axis=1)))

    lo, hi = 0.0, 1.5
    if closest(lo) >= want:
        delta = lo
    else:
        for _ in range(40):
            m = 0.5 * (lo + hi)
            lo, hi = (m, hi) if closest(m) < want else (lo, m)
        delta = hi
    o = np.array([*(mid + delta * n), 0.0])
    return Layout(**{**lay.__dict__, "hw_centre": o})
