"""Pure conversions between ROS messages and numpy / primitives (no ROS imports)."""
