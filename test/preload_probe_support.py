"""A module that announces its import on stdout from C-level file descriptor 1, as
``pybullet`` prints its build banner: the tests of ``fresh_process_per_trial``'s
``preload`` count the announcements."""

from __future__ import annotations

import os

os.write(1, f"preload probe imported in process {os.getpid()}\n".encode())
