"""Cyclone DDS restricted to the loopback interface, for tests and benchmarks.

Every test or benchmark that uses the ``dds`` backend (or plain cyclonedds) runs
with :func:`loopback_env`: ``CYCLONEDDS_URI`` pins Cyclone to ``lo`` with
multicast off and unicast discovery of ``127.0.0.1``, and ``ROS_DOMAIN_ID`` is a
per-run domain so concurrent runs on one machine do not see each other. The
variables must be set before the process creates its first participant (child
processes inherit them).
"""

from __future__ import annotations

import os
from collections.abc import Mapping

from remobot_ros.errors import ConfigError

#: ROS 2 (and Cyclone's port mapping) accept domain ids 0..232; keep clear of 0.
MIN_DOMAIN_ID = 1
MAX_DOMAIN_ID = 232
#: upper bound on participants per domain on this host (unicast discovery probes them)
MAX_PARTICIPANTS = 24


def loopback_uri(*, interface: str = "lo", max_participants: int = MAX_PARTICIPANTS) -> str:
    """A ``CYCLONEDDS_URI`` value (inline XML) that keeps Cyclone on the loopback interface."""
    if not interface or any(c in interface for c in "<>&\"'"):
        raise ConfigError(f"network interface name {interface!r} is invalid")
    if not 1 <= max_participants <= 120:
        raise ConfigError(f"max_participants must be in 1..120, got {max_participants!r}")
    return (
        '<CycloneDDS><Domain Id="any">'
        "<General>"
        f'<Interfaces><NetworkInterface name="{interface}"/></Interfaces>'
        "<AllowMulticast>false</AllowMulticast>"
        "</General>"
        "<Discovery>"
        "<ParticipantIndex>auto</ParticipantIndex>"
        f"<MaxAutoParticipantIndex>{max_participants - 1}</MaxAutoParticipantIndex>"
        '<Peers><Peer Address="127.0.0.1"/></Peers>'
        "</Discovery>"
        "</Domain></CycloneDDS>"
    )


def run_domain_id(*, seed: int | None = None) -> int:
    """A domain id for this run, derived from the process id (or ``seed``) so that
    concurrent runs on one machine differ and a given run is reproducible."""
    value = os.getpid() if seed is None else seed
    return MIN_DOMAIN_ID + value % (MAX_DOMAIN_ID - MIN_DOMAIN_ID + 1)


def loopback_env(
    *, domain_id: int | None = None, base: Mapping[str, str] | None = None
) -> dict[str, str]:
    """A copy of ``base`` (default ``os.environ``) with the loopback URI and a domain id."""
    env = dict(os.environ if base is None else base)
    did = run_domain_id() if domain_id is None else domain_id
    if not MIN_DOMAIN_ID <= did <= MAX_DOMAIN_ID:
        raise ConfigError(f"domain id must be in {MIN_DOMAIN_ID}..{MAX_DOMAIN_ID}, got {did!r}")
    env["CYCLONEDDS_URI"] = loopback_uri()
    env["ROS_DOMAIN_ID"] = str(did)
    return env
