"""remobot_ros: ReMoBot retrieval policy for a Spot mobile manipulator on ROS 2 Jazzy.

The core (this package minus ``nodes`` and ``middleware``) imports no rclpy, no
pybullet, no middleware and no torch at import time. Encoders load torch lazily.

Method: Zhang, Yang, Verdoja, Kyrki, Pajarinen, "ReMoBot: Retrieval-Based Few-Shot
Imitation Learning for Mobile Manipulation" (the paper in shared/seed).
"""

from __future__ import annotations

__version__ = "0.1.0"
