"""Running the real ROS 2 command-line tools and node processes from tests.

Every call inherits the suite's environment (Cyclone on loopback, the run's own
``ROS_DOMAIN_ID``, see ``conftest.py``) and bypasses the ROS 2 daemon
(``--no-daemon`` where the verb has it), so no process outlives the test and no
daemon of another run answers. Used by the ``requires_ros2`` tests only.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO

#: the lines a clean run of a tool must not print (rcutils log levels, rmw's warning)
_NOISE = re.compile(r"\[(WARN|ERROR|FATAL)\]|Failed to parse type hash|Traceback")


def ros2(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    """``ros2 <args>``; raises ``AssertionError`` with its output if it fails."""
    proc = subprocess.run(
        ["ros2", *args], capture_output=True, text=True, timeout=timeout_s, env=dict(os.environ)
    )
    assert proc.returncode == 0, (
        f"ros2 {' '.join(args)} -> {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    )
    return proc


def ros2_until_interrupted(
    *args: str, until: str, timeout_s: float = 30.0, after_s: float = 1.0
) -> tuple[str, str]:
    """Run a tool that runs until Ctrl-C (``ros2 topic hz``) until its stdout shows
    ``until`` (then ``after_s`` more) or ``timeout_s`` passed; (stdout, stderr).

    Waiting for the line, not a fixed time: on a loaded machine the tool's start-up and
    discovery alone can take several seconds."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")  # its lines as they come, not at exit
    proc = subprocess.Popen(
        ["ros2", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    assert proc.stdout is not None
    assert proc.stderr is not None
    out: list[str] = []
    err: list[str] = []
    seen = threading.Event()

    def read(stream: IO[str], into: list[str], watch: bool) -> None:
        for line in stream:
            into.append(line)
            if watch and until in line:
                seen.set()

    readers = [
        threading.Thread(target=read, args=(proc.stdout, out, True), daemon=True),
        threading.Thread(target=read, args=(proc.stderr, err, False), daemon=True),
    ]
    for reader in readers:
        reader.start()
    if seen.wait(timeout_s):
        time.sleep(after_s)
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    for reader in readers:
        reader.join(timeout=5)
    return "".join(out), "".join(err)


def noise(text: str) -> list[str]:
    """The warning, error and traceback lines of a tool's output."""
    return [line for line in text.splitlines() if _NOISE.search(line)]


def node_list() -> list[str]:
    return ros2("node", "list", "--no-daemon", "--spin-time", "1").stdout.split()


def node_info(name: str) -> dict[str, list[str]]:
    """``ros2 node info`` as {section: ["topic: type", ...]} (Subscribers, Publishers,
    Service Servers, ...)."""
    out = ros2("node", "info", name, "--no-daemon", "--spin-time", "1").stdout
    sections: dict[str, list[str]] = {}
    current = None
    for line in out.splitlines():
        if line.startswith("  ") and not line.startswith("    ") and line.strip().endswith(":"):
            current = line.strip()[:-1]
            sections[current] = []
        elif line.startswith("    ") and current is not None:
            sections[current].append(line.strip())
    return sections


def wait_for(cond: Callable[[], bool], *, timeout_s: float, what: str) -> None:
    """Poll ``cond`` (each call may take a while: it runs a tool) until true."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.2)


def start(argv: list[str], log: Path, *, stdin: int | IO[bytes] | None = None) -> subprocess.Popen:
    """Start ``python argv...`` (a node) with its output in ``log``."""
    with log.open("wb") as out:
        return subprocess.Popen(
            [sys.executable, *argv],
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=stdin,
            env=dict(os.environ),
        )


def stop(procs: list[subprocess.Popen], *, timeout_s: float = 15.0) -> list[int]:
    """Ctrl-C each process, then wait; killed (and reported as such) if it hangs."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    codes = []
    for proc in procs:
        try:
            codes.append(proc.wait(timeout=timeout_s))
        except subprocess.TimeoutExpired:
            proc.kill()
            codes.append(proc.wait())
    return codes


def wait_for_line(log: Path, text: str, *, timeout_s: float, proc: subprocess.Popen) -> None:
    """Wait until ``text`` appears in ``log`` (the process must stay alive)."""
    deadline = time.monotonic() + timeout_s
    while text not in log.read_text(errors="replace"):
        assert proc.poll() is None, f"process exited {proc.returncode}:\n{log.read_text()[-3000:]}"
        assert time.monotonic() < deadline, f"no {text!r} in {log}:\n{log.read_text()[-3000:]}"
        time.sleep(0.1)
