"""What the Ctrl-C-inside-a-take tests share: the children's hook, their one waiting
message, and running them (test_middleware_dds_signals, test_middleware_rclpy_signals).

A child is a script that imports this module (it runs with this folder on
``PYTHONPATH``), makes one node with one message waiting for its ``chatter``
subscription, installs :func:`raise_when_entered` for the code the binding runs while it
takes, and spins.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import CodeType, FrameType
from typing import Any

CHILD_TIMEOUT_S = 60.0


def raise_when_entered(code: CodeType, signum: int) -> list[bool]:
    """Profile the thread: ``signum`` is raised the first time ``code`` is entered.

    Returns the list that gets one ``True`` when it was (read it after the spin).
    """
    raised: list[bool] = []

    def hook(frame: FrameType, event: str, _arg: Any) -> None:
        if event == "call" and frame.f_code is code and not raised:
            raised.append(True)
            signal.raise_signal(signum)

    sys.setprofile(hook)
    return raised


def one_message_waiting(ctx: Any) -> None:
    """Publish one String on ``chatter`` once ``ctx``'s subscription matched; let it land."""
    from remobot_ros.middleware import String

    pub = ctx.create_publisher("chatter", "string")
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        ctx.spin_once(0.05)
    pub.publish(String(data="hello"))
    time.sleep(0.3)  # the message is in the reader


def run_child(folder: Path, source: str, *args: str) -> tuple[int, str]:
    """Run ``source`` as a script in ``folder``; its exit status and its output."""
    script = folder / "child.py"
    script.write_text(source)
    here = str(Path(__file__).parent)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(filter(None, [here, os.environ.get("PYTHONPATH")])),
    }
    child = subprocess.run(
        [sys.executable, "-X", "faulthandler", str(script), *args],
        capture_output=True,
        text=True,
        timeout=CHILD_TIMEOUT_S,
        env=env,
    )
    return child.returncode, child.stdout + child.stderr
