"""Runtime side of the contact estimator: the shipped tatic_core config and its loader.

tatic_core does the estimation; this package only says how it is configured, so the daemon,
the CLI and the simulator's evaluation all read the same file.
"""

from tatic.estimation.config import ESTIMATOR_CONFIG, load_estimator_config, make_estimator

__all__ = ["ESTIMATOR_CONFIG", "load_estimator_config", "make_estimator"]
