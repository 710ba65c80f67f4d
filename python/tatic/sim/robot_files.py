"""The Panda description shared with tatic_core: one URDF plus its `<stem>.tatic.json`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tatic.errors import TaticError

ARM_LINKS = tuple(f"panda_link{i}" for i in range(1, 8))
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))


def default_urdf() -> Path:
    return Path(__file__).resolve().parents[1] / "models" / "robots" / "panda" / "panda.urdf"


@dataclass(frozen=True)
class Segment:
    """Capsule centreline a->b (link coordinates) and radius: where a hand can touch a link."""

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    radius: float

    def point(self, s: float) -> NDArray[np.float64]:
        return self.a + s * (self.b - self.a)


@dataclass(frozen=True)
class RobotFiles:
    urdf: Path
    segments: dict[str, Segment]
    viscous: NDArray[np.float64]
    coulomb: NDArray[np.float64]
    coulomb_velocity: float


def load_robot_files(urdf: str | Path | None = None) -> RobotFiles:
    """The robot description as tatic_core reads it.

    The `<stem>.tatic.json` file is parsed once, by tatic_core's Rust parser (the one the
    estimator uses), so the simulator and the estimator can never disagree about it.
    """
    import tatic_core as tc

    path = Path(urdf) if urdf else default_urdf()
    if not path.is_file():
        raise TaticError(f"robot URDF not found: {path}")
    meta = path.with_name(path.stem + ".tatic.json")
    if not meta.is_file():
        raise TaticError(f"robot metadata not found next to the URDF: {meta}")
    try:
        robot = tc.Robot.from_urdf(str(path), robot_file=str(meta))
        segs = {}
        for name in ARM_LINKS:
            a, b, radius = robot.contact_segment(name)
            segs[name] = Segment(np.asarray(a, float), np.asarray(b, float), float(radius))
    except ValueError as exc:
        raise TaticError(f"{meta}: {exc}") from None
    fr = robot.friction
    return RobotFiles(
        urdf=path,
        segments=segs,
        viscous=np.asarray(fr["viscous"], float),
        coulomb=np.asarray(fr["coulomb"], float),
        coulomb_velocity=float(fr["coulomb_velocity"]),
    )
