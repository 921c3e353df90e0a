"""Topic names and message types (DESIGN.md), defined once.

Names are relative, so namespaces and remapping work as usual in ROS 2. Bags
store the absolute form (``/`` + name), see :func:`absolute`.
"""

from __future__ import annotations

#: ``sensor_msgs/msg/Image`` (rgb8 or bgr8, 640x480), published by the executor.
IMAGE_TOPIC = "body_camera/image"
#: ``std_msgs/msg/String`` whose ``data`` is a primitive name; policy node or teleop.
COMMAND_TOPIC = "remobot/command"
#: ``std_msgs/msg/String``: the primitive just completed; published by the executor.
EXECUTED_TOPIC = "remobot/executed"

IMAGE_TYPE = "sensor_msgs/msg/Image"
STRING_TYPE = "std_msgs/msg/String"

#: Default camera geometry of the body camera.
CAMERA_WIDTH = 640
CAMERA_HEIGHT = 480


def absolute(topic: str) -> str:
    """``"remobot/command"`` -> ``"/remobot/command"`` (the form bags record)."""
    return topic if topic.startswith("/") else "/" + topic
