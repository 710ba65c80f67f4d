"""tatic: task-level intent from brief physical corrections on torque-sensing robot arms.

The 1 kHz estimator lives in the Rust extension ``tatic_core``; this package holds the
Python layers (robot files, simulation, dataset generation, CLI).
"""

__version__ = "0.1.0"
