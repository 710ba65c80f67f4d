"""The Panda description shared with tatic_core: one URDF plus its `<stem>.tatic.json`."""

from __future__ import annotations

import json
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
    path = Path(urdf) if urdf else default_urdf()
    if not path.is_file():
        raise TaticError(f"robot URDF not found: {path}")
    meta = path.with_name(path.stem + ".tatic.json")
    if not meta.is_file():
        raise TaticError(f"robot metadata not found next to the URDF: {meta}")
    data = json.loads(meta.read_text())
    if data.get("schema") != "tatic.robot/1":
        raise TaticError(f"{meta}: expected schema 'tatic.robot/1'")
    segs = {
        name: Segment(np.asarray(v["a"], float), np.asarray(v["b"], float), float(v["radius"]))
        for name, v in data["contact"].items()
    }
    missing = [n for n in ARM_LINKS if n not in segs]
    if missing:
        raise TaticError(f"{meta}: no contact segment for {', '.join(missing)}")
    fr = data.get("friction", {})
    return RobotFiles(
        urdf=path,
        segments=segs,
        viscous=np.asarray(fr.get("viscous", [0.0] * 7), float),
        coulomb=np.asarray(fr.get("coulomb", [0.0] * 7), float),
        coulomb_velocity=float(fr.get("coulomb_velocity", 0.02)),
    )
