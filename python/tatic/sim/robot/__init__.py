"""The robot process `tatic sim`: executor (IK, speed, hold, CBF), scenario person, Zenoh loop."""
