"""Imported once by the fork server that starts fresh trial processes
(:func:`remobot_ros.eval.executors._fresh_context`): what every trial process would
otherwise import again, seconds each time. Nothing here runs an episode or opens a
physics client, so the processes forked from it start clean.
"""

from __future__ import annotations

import contextlib

import numpy  # noqa: F401

import remobot_ros.eval.executors
import remobot_ros.policies  # noqa: F401
from remobot_ros.errors import MissingDependencyError
from remobot_ros.retrieval.transport import load_solver

with contextlib.suppress(MissingDependencyError):
    load_solver()  # POT: ReMoBot's trajectory filter
