"""A ROS 2 node on an existing Zenoh session, speaking rmw_zenoh directly (no bridge).

The node declares its `NN` liveliness token; each publisher declares a Zenoh publisher on the
topic's data key and its `MP` token, and puts CDR samples with rmw_zenoh's attachment. That
is all `ros2 topic list` / `ros2 topic echo` on an rmw_zenoh system need to see the topic
(the session must reach their Zenoh router or peers; tatic only ever connects on loopback).
"""

from __future__ import annotations

import threading
import time
from typing import Any

from tatic.ros2 import messages
from tatic.ros2.attachment import Attachment
from tatic.ros2.keys import (
    NodeInfo,
    QoS,
    entity_gid,
    entity_token,
    fully_qualified,
    node_token,
    topic_key,
)


def session_id(session: Any) -> str:
    """The Zenoh session id as rmw_zenoh writes it into tokens (its string form)."""
    return str(session.info.zid())


class Publisher:
    def __init__(self, node: Node, entity_id: int, name: str, ros_type: str,
                 qos: QoS) -> None:
        self.fq_name = fully_qualified(node.info.namespace, name)
        self.ros_type = ros_type
        thash = messages.type_hash(ros_type, node.distro)
        self.key = topic_key(node.info.domain_id, self.fq_name, ros_type, thash)
        self.token_key = entity_token(node.info, entity_id, "MP", self.fq_name, ros_type,
                                      thash, qos)
        self.gid = entity_gid(self.token_key)
        self._pub = node.session.declare_publisher(self.key)
        self._token = node.session.liveliness().declare_token(self.token_key)
        self._seq = 0
        self._lock = threading.Lock()
        self.published = 0

    def publish(self, msg: Any) -> None:
        if msg.__msgtype__ != self.ros_type:
            raise TypeError(f"{self.fq_name} carries {self.ros_type}, not {msg.__msgtype__}")
        payload = messages.encode(msg)
        with self._lock:
            # rmw_zenoh numbers a publisher's samples from 1.
            self._seq += 1
            att = Attachment(self._seq, time.time_ns(), self.gid).encode()
            self._pub.put(payload, attachment=att)
            self.published += 1

    def close(self) -> None:
        self._token.undeclare()
        self._pub.undeclare()


class Node:
    """One ROS 2 node; entity ids are handed out from 1 (the node itself is 0)."""

    def __init__(self, session: Any, name: str, namespace: str = "/", domain_id: int = 0,
                 distro: str = "jazzy") -> None:
        self.session = session
        self.distro = distro
        messages.type_hash(messages.STRING, distro)  # a bad distro fails here, not later
        self.info = NodeInfo(domain_id=domain_id, session_id=session_id(session), node_id=0,
                             namespace=namespace, name=name)
        self.token_key = node_token(self.info)
        self._token = session.liveliness().declare_token(self.token_key)
        self._next_id = 1
        self.publishers: list[Publisher] = []

    def create_publisher(self, name: str, ros_type: str, qos: QoS | None = None) -> Publisher:
        p = Publisher(self, self._next_id, name, ros_type, qos or QoS())
        self._next_id += 1
        self.publishers.append(p)
        return p

    def close(self) -> None:
        for p in self.publishers:
            p.close()
        self.publishers.clear()
        self._token.undeclare()
