"""Pure conversions between ROS messages and numpy / primitives (no ROS imports).

Duck-typed on message fields, so the same code serves rclpy messages, ``rosbags``
messages and DDS structs::

    rgb = image_to_rgb(msg)                       # (H, W, 3) uint8 RGB
    fields = rgb_to_image_fields(rgb, "bgr8")     # Image fields as a dict
    prim = string_to_primitive(cmd)               # std_msgs/String -> Primitive
"""

from __future__ import annotations

from msg_adapters.image import (
    CHANNELS,
    ENCODINGS,
    image_from_rgb,
    image_to_rgb,
    rgb_to_image_fields,
)
from msg_adapters.string import (
    primitive_to_string_data,
    string_from_primitive,
    string_to_primitive,
)

__all__ = [
    "CHANNELS",
    "ENCODINGS",
    "image_from_rgb",
    "image_to_rgb",
    "primitive_to_string_data",
    "rgb_to_image_fields",
    "string_from_primitive",
    "string_to_primitive",
]
