"""Intent-driven motion adaptation (Sec. IV-F): Guide, Yield, Slow, Switch, Stop.

    from tatic.adapt import AdaptConfig, MotionAdapter, sanitize
    ad = MotionAdapter(AdaptConfig())
    ad.new_path(path)                        # from the planner (tatic.adapt.path.arc_path)
    eff = ad.commit("guide", sanitize(model_output), E, sigma, stamp, O_hw, R_hw, admissible)
    eff.commands                             # bounded tatic.command/1 bodies for the robot

Nothing here imports the simulator; the robot side uses `tatic.adapt.cbf` for keep-out zones.
"""

from tatic.adapt.bounds import Sane, sanitize
from tatic.adapt.config import AdaptConfig
from tatic.adapt.layer import Effect, MotionAdapter
from tatic.adapt.path import Path, Zone, arc_path
from tatic.adapt.stop import TapConfig, TapDetector

__all__ = ["AdaptConfig", "Effect", "MotionAdapter", "Path", "Sane", "TapConfig",
           "TapDetector", "Zone", "arc_path", "sanitize"]
