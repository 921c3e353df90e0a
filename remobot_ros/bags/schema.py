"""The bag layout shared by the writer, the reader and repair: typestore, topics, QoS.

Layout (DESIGN.md): a rosbag2 directory holding ``metadata.yaml`` and one MCAP
file, with ``/body_camera/image`` (sensor_msgs/msg/Image, rgb8),
``/remobot/command`` and ``/remobot/executed`` (std_msgs/msg/String).
``metadata.yaml`` is version 9, the version rosbag2's jazzy branch writes
(``offered_qos_profiles`` as a list of maps with policy names, not a string).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

from remobot_ros.optional import require
from remobot_ros.topics import COMMAND_TOPIC, EXECUTED_TOPIC, IMAGE_TOPIC, IMAGE_TYPE, STRING_TYPE
from remobot_ros.topics import absolute as _absolute

if TYPE_CHECKING:
    from rosbags.interfaces import Qos
    from rosbags.typesys.store import Typestore

#: rosbag2 metadata version of the jazzy branch (``BagMetadata::version``).
METADATA_VERSION = 9
#: ``header.frame_id`` of recorded camera images.
CAMERA_FRAME_ID = "body_camera"
#: Name of the staging directory suffix used while a recording is open.
PARTIAL_SUFFIX = ".partial"
#: Sidecar file in a staging directory: the facts, so repair can restore them.
FACTS_SIDECAR = "remobot_facts.json"

IMAGE = _absolute(IMAGE_TOPIC)
COMMAND = _absolute(COMMAND_TOPIC)
EXECUTED = _absolute(EXECUTED_TOPIC)
#: topic -> message type, in the order connections are added.
BAG_TOPICS: dict[str, str] = {IMAGE: IMAGE_TYPE, COMMAND: STRING_TYPE, EXECUTED: STRING_TYPE}


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The ROS 2 Jazzy typestore of ``rosbags`` (Humble's on older rosbags releases)."""
    typesys = require("rosbags.typesys", purpose="demonstration bags")
    stores = typesys.Stores
    store = getattr(stores, "ROS2_JAZZY", None) or stores.ROS2_HUMBLE
    return typesys.get_typestore(store)


def qos_profiles(topic: str) -> list[Qos]:
    """The QoS a recorder would have seen offered on ``topic``.

    Camera images: best effort, keep last 5 (sensor data); strings: reliable, keep
    last 10. Durations 0/0 mean "unspecified" (infinite), as rosbag2 writes them.
    """
    interfaces = require("rosbags.interfaces", purpose="demonstration bags")
    zero = interfaces.QosTime(sec=0, nsec=0)
    sensor = topic == IMAGE
    return [
        interfaces.Qos(
            history=interfaces.QosHistory.KEEP_LAST,
            depth=5 if sensor else 10,
            reliability=(
                interfaces.QosReliability.BEST_EFFORT
                if sensor
                else interfaces.QosReliability.RELIABLE
            ),
            durability=interfaces.QosDurability.VOLATILE,
            deadline=zero,
            lifespan=zero,
            liveliness=interfaces.QosLiveliness.AUTOMATIC,
            liveliness_lease_duration=zero,
            avoid_ros_namespace_conventions=False,
        )
    ]
