"""Install profiles: `pip install .` is the runtime for a real arm; extras add the rest.

A subcommand whose extra is missing fails with one line naming the extra to install.
"""

from __future__ import annotations

import importlib.util
import sys

from tatic.errors import TaticError

# The optional modules, and the extra (pyproject.toml) that installs each.
MODULE_EXTRA = {"mujoco": "sim", "matplotlib": "sim", "h5py": "sim", "torch": "train",
                "sklearn": "baselines", "threadpoolctl": "baselines", "franky": "franka",
                "franky_sim": "franka-sim"}
# Where a command's needs span several extras, the one that covers them all.
COMMAND_EXTRA = {"demo": "sim", "sim": "sim", "dataset": "sim", "train": "train",
                 "evaluate": "train", "reproduce": "all", "driver": "franka",
                 "demo --robot franky-sim": "franka-sim"}


class MissingExtra(TaticError):
    pass


def _line(command: str, module: str) -> str:
    extra = COMMAND_EXTRA.get(command) or MODULE_EXTRA[module]
    return (f"needs the '{extra}' extra ({module} is not installed): "
            f"pip install \".[{extra}]\" from the tatic repository")


def _installed(module: str) -> bool:
    if module in sys.modules:
        return sys.modules[module] is not None
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def require(command: str, *modules: str) -> None:
    """Fail before any work starts when `command` needs a module that is not installed."""
    for m in modules:
        if not _installed(m):
            raise MissingExtra(_line(command, m))


def explain(exc: ModuleNotFoundError, command: str) -> str | None:
    """The one-line error for a missing optional module, or None (a real bug: re-raise)."""
    root = (exc.name or "").split(".")[0]
    return _line(command, root) if root in MODULE_EXTRA else None
