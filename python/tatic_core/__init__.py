"""tatic_core: TATIC's 1 kHz contact estimator, in Rust (see the `.pyi` stub for the API)."""

from .tatic_core import (  # noqa: F401
    CONFIG_KEYS,
    ContactEstimator,
    Forest,
    Robot,
    StepResult,
    TcnStream,
    TreesStream,
    __version__,
    fit_contact,
    isolate_contact,
    lowpass_first_order,
)

__all__ = [
    "CONFIG_KEYS",
    "ContactEstimator",
    "Forest",
    "Robot",
    "StepResult",
    "TcnStream",
    "TreesStream",
    "fit_contact",
    "isolate_contact",
    "lowpass_first_order",
]
