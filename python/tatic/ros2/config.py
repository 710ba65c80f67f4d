"""`[ros2]` in the daemon's config: what the daemon also publishes as ROS 2 topics."""

from __future__ import annotations

from dataclasses import dataclass

from tatic.errors import TaticError


@dataclass(frozen=True)
class Ros2Config:
    enabled: bool = False
    domain_id: int = 0  # ROS_DOMAIN_ID of the ROS 2 system to join
    distro: str = "jazzy"  # "jazzy" (and later: RIHS01 type hashes) or "humble"
    namespace: str = ""  # empty: /{key prefix}, e.g. /tatic/arm0
    node: str = "tatic_daemon"
    frame_id: str = "world"  # header.frame_id of the contact messages
    depth: int = 10  # KEEP_LAST depth announced for every topic (rclcpp's usual 10)
    status_period_s: float = 1.0  # the status topic's period (0: never)

    def validate(self, where: str = "ros2") -> None:
        if self.distro not in ("jazzy", "humble"):
            raise TaticError(f"config: {where}.distro must be jazzy or humble")
        if not 0 <= self.domain_id <= 232:
            raise TaticError(f"config: {where}.domain_id must be in 0..232")
        if self.depth < 1 or self.status_period_s < 0:
            raise TaticError(f"config: {where}.depth must be >= 1 and status_period_s >= 0")

    def resolved_namespace(self, key_prefix: str) -> str:
        return self.namespace or "/" + key_prefix.strip("/")
