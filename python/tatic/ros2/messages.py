"""The standard ROS 2 messages tatic publishes, CDR-encoded with `rosbags` (pure Python).

Type definitions and their RIHS01 hashes (REP 2016) come from rosbags' bundled Jazzy type
store, so nothing here re-states a message layout; the tests check the hashes against the
values ROS 2 publishes.

- intent events and the status: `std_msgs/msg/String`, the same JSON as on the tatic keys;
- the contact force: `geometry_msgs/msg/WrenchStamped` (force, N; torque zero: the estimator
  fits a pure force at a point), world frame;
- its point of application: `geometry_msgs/msg/PointStamped` (m, world frame) with the same
  header stamp, published only while a link is isolated.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

from tatic.ros2.keys import HUMBLE_TYPE_HASH

STRING = "std_msgs/msg/String"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
TYPES = (STRING, WRENCH_STAMPED, POINT_STAMPED)
DISTROS = ("jazzy", "humble")


@lru_cache(maxsize=1)
def typestore() -> Any:
    try:
        from rosbags.typesys import Stores, get_typestore
    except ModuleNotFoundError:
        from tatic.errors import TaticError

        raise TaticError("[ros2] needs the rosbags library: pip install rosbags") from None
    return get_typestore(Stores.ROS2_JAZZY)


def type_hash(ros_type: str, distro: str = "jazzy") -> str:
    if distro not in DISTROS:
        raise ValueError(f"ROS 2 distro {distro!r} is not one of {DISTROS}")
    return HUMBLE_TYPE_HASH if distro == "humble" else str(typestore().hash_rihs01(ros_type))


def encode(msg: Any) -> bytes:
    """CDR, little-endian, with its 4-byte encapsulation header (what rmw publishes)."""
    return bytes(typestore().serialize_cdr(msg, msg.__msgtype__))


def decode(data: bytes, ros_type: str) -> Any:
    return typestore().deserialize_cdr(data, ros_type)


def _header(stamp: float, frame_id: str) -> Any:
    t = typestore().types
    sec = math.floor(stamp)
    nsec = min(int(round((stamp - sec) * 1e9)), 999_999_999)
    return t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=nsec), frame_id=frame_id)


def string(text: str) -> Any:
    return typestore().types[STRING](data=text)


def wrench_stamped(stamp: float, frame_id: str, force: Any) -> Any:
    t = typestore().types
    v3 = t["geometry_msgs/msg/Vector3"]
    f = [float(x) for x in force]
    return t[WRENCH_STAMPED](header=_header(stamp, frame_id), wrench=t["geometry_msgs/msg/Wrench"](
        force=v3(x=f[0], y=f[1], z=f[2]), torque=v3(x=0.0, y=0.0, z=0.0)))


def point_stamped(stamp: float, frame_id: str, point: Any) -> Any:
    t = typestore().types
    p = [float(x) for x in point]
    return t[POINT_STAMPED](header=_header(stamp, frame_id),
                            point=t["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]))
