"""The simulated episode's status on ``remobot/episode``: one JSON object per message.

The sim bridge publishes an :class:`EpisodeStatus` after every reset and every
primitive (and when it rejects a command), latched (transient local, depth 1) so a
node started later still gets the current one. Readers: the policy node (stops
deciding when ``done``), the recorder (success of a demonstration), ``remobot demo``
(progress and the GIF), and people (``ros2 topic echo /remobot/episode``).

Fields (all present in every message)::

    {"task": "table_uncover", "variation": "default", "seed": 0,
     "episode": 0,            # counts resets since the bridge started (0 = first episode)
     "step": 3, "max_steps": 80,
     "primitive": "arm_down", # the primitive just executed (null after a reset)
     "stages": {"approach": true, "grasp": false, "uncover": false},
     "success": false, "done": false,
     "terminated": false, "truncated": false,
     "noop": false, "noop_reason": null,
     "frame_stamp_ns": 1700000000123456789,   # stamp of the body camera frame of this state
     "rejected": 0}           # commands rejected so far in this episode
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

from remobot_ros.errors import ConfigError
from remobot_ros.middleware import QoS

#: QoS of ``remobot/episode``: reliable, latched (late joiners get the last status).
EPISODE_QOS = QoS(reliable=True, depth=1, transient_local=True)
#: for subscribers that need every status, not only the newest (matches EPISODE_QOS)
EPISODE_HISTORY_QOS = QoS(reliable=True, depth=100, transient_local=True)


@dataclass(kw_only=True)
class EpisodeStatus:
    """One ``remobot/episode`` message (see the module doc for the fields)."""

    task: str
    variation: str = "default"
    seed: int = 0
    episode: int = 0
    step: int = 0
    max_steps: int = 0
    primitive: str | None = None
    stages: dict[str, bool] = field(default_factory=dict)
    success: bool = False
    done: bool = False
    terminated: bool = False
    truncated: bool = False
    noop: bool = False
    noop_reason: str | None = None
    frame_stamp_ns: int = 0
    rejected: int = 0

    def to_json(self) -> str:
        """The ``String.data`` of this status (keys sorted, one line)."""
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, data: str) -> EpisodeStatus:
        """Parse a ``remobot/episode`` message.

        Raises:
            ConfigError: not a JSON object with at least ``task``, or a field of the
                wrong type; unknown keys are ignored (newer bridges may add some).
        """
        try:
            raw: Any = json.loads(data)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"episode status is not JSON ({exc}): {data[:80]!r}") from None
        if not isinstance(raw, dict) or not isinstance(raw.get("task"), str):
            raise ConfigError(f"episode status must be a JSON object with a task: {data[:80]!r}")
        known = {k: v for k, v in raw.items() if k in cls.__dataclass_fields__}
        status = cls(**known)
        for name in ("seed", "episode", "step", "max_steps", "frame_stamp_ns", "rejected"):
            value = getattr(status, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"episode status field {name!r} must be an int, got {value!r}")
        if not isinstance(status.stages, dict):
            raise ConfigError(f"episode status stages must be an object, got {status.stages!r}")
        return status

    def stages_text(self) -> str:
        """``"approach+ grasp- uncover-"``: each stage with ``+`` reached, ``-`` not yet."""
        return " ".join(f"{name}{'+' if ok else '-'}" for name, ok in self.stages.items())
