"""The Spot executor: primitives to a real Spot through the Boston Dynamics SDK.

* :mod:`~remobot_ros.spot.config`: :class:`SpotConfig`, credentials (env or file).
* :mod:`~remobot_ros.spot.geometry`, :mod:`~remobot_ros.spot.plan`: SDK-free goals
  (target poses, frames, timeouts) of each primitive.
* :mod:`~remobot_ros.spot.commands`, :mod:`~remobot_ros.spot.camera`: protos of
  ``bosdyn-client`` built from those goals, feedback and images read back.
* :mod:`~remobot_ros.spot.executor`: :class:`SpotExecutor` (the SDK clients).
* :mod:`~remobot_ros.spot.gate`: one primitive at a time, the busy policy.

Importing this package imports no SDK; ``pip install 'remobot_ros[spot]'`` provides it.
"""

from __future__ import annotations

from remobot_ros.spot.config import Credentials, SpotConfig, load_credentials
from remobot_ros.spot.errors import (
    CameraError,
    CommandError,
    ConnectionFailedError,
    CredentialsError,
    EstopError,
    LeaseError,
    PowerError,
    SpotError,
)
from remobot_ros.spot.gate import Admission, CommandGate, Verdict
from remobot_ros.spot.plan import ArmStep, BodyStep, GripperStep, Motion, RobotPoses, plan_motion

__all__ = [
    "Admission",
    "ArmStep",
    "BodyStep",
    "CameraError",
    "CommandError",
    "CommandGate",
    "ConnectionFailedError",
    "Credentials",
    "CredentialsError",
    "EstopError",
    "GripperStep",
    "LeaseError",
    "Motion",
    "PowerError",
    "RobotPoses",
    "SpotConfig",
    "SpotError",
    "Verdict",
    "load_credentials",
    "plan_motion",
]
