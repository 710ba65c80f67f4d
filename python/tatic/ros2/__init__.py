"""ROS 2 on Zenoh through rmw_zenoh's own formats: tatic's outputs as ROS 2 topics, no bridge.

`keys` (key expressions, liveliness tokens, QoS, GIDs), `attachment`, `messages` (CDR via
rosbags), `node` (a node and its publishers on a Zenoh session), `outputs` (what the daemon
publishes with `[ros2] enabled = true`). See docs/ros2.md.
"""
