"""The daemon's outputs as ROS 2 topics (`[ros2] enabled = true`), beside its own Zenoh keys.

Topics, relative to the namespace (default `/tatic/{robot}`):

| topic              | type                            | when                               |
|--------------------|---------------------------------|------------------------------------|
| `intent`           | std_msgs/msg/String             | every intent event (the same JSON) |
| `contact/wrench`   | geometry_msgs/msg/WrenchStamped | every semantic step in contact     |
| `contact/point`    | geometry_msgs/msg/PointStamped  | the same steps, while a link is isolated |
| `status`           | std_msgs/msg/String             | every `status_period_s` (the status JSON) |

Header stamps are the robot's clock (the state's `stamp`), frame `frame_id`. The daemon calls
these methods from its worker and timer threads; each publisher serializes its own puts.
"""

from __future__ import annotations

from typing import Any

from tatic.errors import TaticError
from tatic.ros2 import messages
from tatic.ros2.config import Ros2Config
from tatic.ros2.keys import QoS
from tatic.ros2.node import Node


class Ros2Outputs:
    def __init__(self, session: Any, cfg: Ros2Config, key_prefix: str) -> None:
        cfg.validate()
        self.cfg = cfg
        messages.typestore()  # fails with one line if rosbags is missing
        try:
            self.node = Node(session, cfg.node, cfg.resolved_namespace(key_prefix),
                             cfg.domain_id, cfg.distro)
        except ValueError as exc:
            raise TaticError(f"config: ros2: {exc}") from None
        qos = QoS(depth=cfg.depth)
        self.intent_pub = self.node.create_publisher("intent", messages.STRING, qos)
        self.wrench_pub = self.node.create_publisher("contact/wrench", messages.WRENCH_STAMPED,
                                                     qos)
        self.point_pub = self.node.create_publisher("contact/point", messages.POINT_STAMPED, qos)
        self.status_pub = self.node.create_publisher("status", messages.STRING, qos)

    def intent(self, data: bytes) -> None:
        self.intent_pub.publish(messages.string(data.decode()))

    def contact(self, msg: dict[str, Any]) -> None:
        stamp, frame = float(msg["stamp"]), self.cfg.frame_id
        self.wrench_pub.publish(messages.wrench_stamped(stamp, frame, msg["force"]))
        if msg.get("point") is not None:
            self.point_pub.publish(messages.point_stamped(stamp, frame, msg["point"]))

    def status(self, data: bytes) -> None:
        self.status_pub.publish(messages.string(data.decode()))

    def close(self) -> None:
        self.node.close()
