"""Errors of the Spot executor, each one a user can act on.

All derive from :class:`SpotError` (a :class:`~remobot_ros.errors.RemobotError`), and
the message says what to do: set credentials, release the E-Stop, free the lease, ...
SDK exceptions are translated into these in :mod:`remobot_ros.spot.executor`; the
original exception is kept as ``__cause__``. Messages never contain a password.
"""

from __future__ import annotations

from remobot_ros.errors import RemobotError


class SpotError(RemobotError, RuntimeError):
    """The robot cannot do what was asked; the message says why and what to do."""


class CredentialsError(SpotError):
    """No usable username/password (environment or credentials file)."""


class ConnectionFailedError(SpotError):
    """The robot cannot be reached or refused the login."""


class EstopError(SpotError):
    """The robot is E-Stopped, or no E-Stop endpoint is registered."""


class LeaseError(SpotError):
    """The body lease is held by someone else (tablet, another client) or was lost."""


class PowerError(SpotError):
    """The motors are off and could not (or may not) be powered on."""


class CommandError(SpotError):
    """A robot command was refused, failed, or did not finish before its timeout."""


class CameraError(SpotError):
    """The camera image could not be fetched or decoded."""
