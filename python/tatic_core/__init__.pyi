"""Type stubs of the Rust extension. Units SI, world z up, arrays float64 numpy.

Batched forms take (N, n) and return (N, ...). Bad input raises ValueError.
"""

from os import PathLike
from typing import Any, TypedDict

import numpy as np
import numpy.typing as npt

__version__: str
CONFIG_KEYS: list[str]

ArrayLike = npt.ArrayLike
F64 = npt.NDArray[np.float64]
Link = str | int

class FitResult(TypedDict):
    link: int
    s: float
    f: F64
    cost: float
    point: F64

class IsolationResult(FitResult):
    costs: list[float]

class Robot:
    @staticmethod
    def from_urdf(
        path: str | PathLike[str],
        joints: list[str] | None = None,
        robot_file: str | PathLike[str] | None = None,
    ) -> Robot: ...
    @staticmethod
    def from_urdf_string(
        text: str, joints: list[str] | None = None, robot_file_text: str | None = None
    ) -> Robot: ...
    @property
    def name(self) -> str: ...
    @property
    def dof(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def link_names(self) -> list[str]: ...
    @property
    def frame_names(self) -> list[str]: ...
    @property
    def gravity(self) -> F64: ...
    @gravity.setter
    def gravity(self, g: ArrayLike) -> None: ...
    @property
    def friction(self) -> dict[str, Any]: ...
    def set_friction(
        self, viscous: list[float], coulomb: list[float], coulomb_velocity: float = 0.02
    ) -> None: ...
    def friction_torque(self, qd: ArrayLike) -> F64: ...
    def contact_segment(self, link: Link) -> tuple[F64, F64, float]: ...
    def set_contact_segment(
        self, link: Link, a: ArrayLike, b: ArrayLike, radius: float
    ) -> None: ...
    def rnea(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> F64: ...
    def mass_matrix(self, q: ArrayLike) -> F64: ...
    def nonlinear_effects(self, q: ArrayLike, qd: ArrayLike) -> F64: ...
    def gravity_torque(self, q: ArrayLike) -> F64: ...
    def coriolis_matrix(self, q: ArrayLike, qd: ArrayLike) -> F64: ...
    def link_pose(self, q: ArrayLike, link: Link) -> tuple[F64, F64]: ...
    def point_jacobian(self, q: ArrayLike, link: Link, point: ArrayLike) -> F64: ...

class StepResult:
    @property
    def tau_ext(self) -> F64: ...
    @property
    def eta(self) -> float: ...
    @property
    def eta_bar(self) -> float: ...
    @property
    def contact(self) -> bool: ...
    @property
    def link(self) -> int: ...
    @property
    def link_rule(self) -> int: ...
    @property
    def link_fit(self) -> int: ...

class ContactEstimator:
    def __init__(self, robot: Robot, config: dict[str, Any] | None = None) -> None: ...
    @property
    def config(self) -> dict[str, Any]: ...
    def reset(self) -> None: ...
    def step(
        self, q: ArrayLike, qd: ArrayLike, tau_meas: ArrayLike, qdd: ArrayLike | None = None
    ) -> StepResult: ...
    def process(
        self, Q: ArrayLike, QD: ArrayLike, TAU: ArrayLike, QDD: ArrayLike | None = None
    ) -> dict[str, Any]: ...
    def last_fit(self) -> IsolationResult | None: ...

def fit_contact(
    robot: Robot,
    link: Link,
    Q: ArrayLike,
    TAU_EXT: ArrayLike,
    f_max: float = 150.0,
    reg: float = 1e-6,
    grid: int = 21,
    weights: list[float] | None = None,
) -> FitResult: ...
def isolate_contact(
    robot: Robot,
    Q: ArrayLike,
    TAU_EXT: ArrayLike,
    start: Link = 0,
    f_max: float = 150.0,
    reg: float = 1e-6,
    grid: int = 21,
    margin: float = 0.1,
    min_gain: float = 0.0,
    weights: list[float] | None = None,
) -> IsolationResult: ...
