"""Read demonstration bags: a streaming message reader and the demonstration view.

Accepts a rosbag2 directory (MCAP or sqlite3 storage) or a bare ``.mcap`` /
``.db3`` file, e.g. one written by the ``mcap`` + ``mcap-ros2-support`` writer.

Pairing rule (DESIGN.md): each command on ``/remobot/command`` is paired with the
newest image stamped at or before it; a command with no earlier image is dropped
and counted. An image's stamp is its ``header.stamp`` (the bag's log time when the
header stamp is zero); a command's stamp is its log time.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from msg_adapters import image_to_rgb, string_to_primitive
from remobot_ros.bags.facts import EpisodeFacts, status_from_custom_data
from remobot_ros.bags.schema import COMMAND, EXECUTED, IMAGE, PARTIAL_SUFFIX, typestore
from remobot_ros.errors import BagError, ImageConversionError, UnknownPrimitiveError
from remobot_ros.optional import require

_STORAGE_SUFFIXES = (".mcap", ".db3")


@dataclass(frozen=True)
class BagMessage:
    """One decoded message. ``value`` is a ``rosbags`` message (duck-typed fields)."""

    topic: str
    msgtype: str
    stamp_ns: int
    value: Any


@dataclass
class Demonstration:
    """A demonstration as (frame, action) pairs, M of them.

    Attributes:
        frames: (M, H, W, 3) uint8 RGB, the image paired with each command.
        actions: (M,) int64 primitive ids.
        image_stamps_ns: (M,) int64 stamp of each paired image.
        command_stamps_ns: (M,) int64 stamp of each command.
        facts: the episode facts, ``None`` for bags not written by remobot.
        dropped_commands: commands with no image stamped at or before them.
        num_images: images in the bag (paired or not).
        status: ``complete``, ``interrupted`` or ``repaired``.
        path: where it was read from.
    """

    frames: np.ndarray
    actions: np.ndarray
    image_stamps_ns: np.ndarray
    command_stamps_ns: np.ndarray
    facts: EpisodeFacts | None
    dropped_commands: int
    num_images: int
    status: str = "complete"
    path: Path | None = None
    executed: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.actions)


def pair_commands(image_stamps_ns: Sequence[int], command_stamps_ns: Sequence[int]) -> np.ndarray:
    """Index of the image paired with each command, or -1 when it is dropped.

    Args:
        image_stamps_ns: (N,) image stamps, in recording order (not necessarily sorted).
        command_stamps_ns: (K,) command stamps.

    Returns:
        (K,) int64 indices into ``image_stamps_ns``: the newest image stamped at or
        before the command (among equal stamps, the one recorded last); -1 if none.
    """
    images = np.asarray(image_stamps_ns, dtype=np.int64).reshape(-1)
    commands = np.asarray(command_stamps_ns, dtype=np.int64).reshape(-1)
    order = np.argsort(images, kind="stable")
    position = np.searchsorted(images[order], commands, side="right") - 1
    paired = np.full(commands.shape, -1, dtype=np.int64)
    ok = position >= 0
    paired[ok] = order[position[ok]]
    return paired


def check_bag_path(path: str | os.PathLike[str]) -> Path:
    """Return ``path`` as a Path if it names a finished bag, else raise a useful error."""
    path = Path(path)
    if path.name.endswith(PARTIAL_SUFFIX):
        raise BagError(f"{path} is an unfinished recording: run `remobot bags repair {path}` first")
    if not path.exists():
        if Path(str(path) + PARTIAL_SUFFIX).exists():
            raise BagError(
                f"{path} was not closed (found {path.name}{PARTIAL_SUFFIX}): run "
                f"`remobot bags repair {path}{PARTIAL_SUFFIX}`"
            )
        raise BagError(f"bag {path} does not exist")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        if any(p.suffix in _STORAGE_SUFFIXES for p in path.iterdir()):
            raise BagError(f"{path} has no metadata.yaml: run `remobot bags repair {path}`")
        raise BagError(f"{path} is not a rosbag2 directory (no metadata.yaml)")
    if path.is_file() and path.suffix not in _STORAGE_SUFFIXES:
        raise BagError(f"{path}: expected a rosbag2 directory, a .mcap or a .db3 file")
    return path


def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a bag directory's ``metadata.yaml`` ({} for files)."""
    path = check_bag_path(path)
    if path.is_file():
        return {}
    yaml = require("yaml", purpose="reading bag metadata")
    try:
        text = (path / "metadata.yaml").read_text(encoding="utf-8")
        loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
        info = yaml.load(text, Loader=loader)["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagError(f"{path}/metadata.yaml is unreadable: {exc}") from None
    if not isinstance(info, dict):
        raise BagError(f"{path}/metadata.yaml: rosbag2_bagfile_information is not a mapping")
    return info


def read_facts(path: str | os.PathLike[str]) -> tuple[EpisodeFacts | None, str]:
    """(facts, status) from metadata only; facts are ``None`` for non-remobot bags."""
    info = read_metadata(path)
    custom = info.get("custom_data") or {}
    status = status_from_custom_data(custom, where=str(path))
    if "remobot.task" not in custom:  # not a remobot bag, or repaired without facts
        return None, status
    return EpisodeFacts.from_custom_data(custom, where=str(path)), status


def _storage_file(path: Path) -> Path:
    """The bag's single plain MCAP file when that is all there is to read, else ``path``.

    Reading the MCAP file directly skips a second parse of ``metadata.yaml`` (the
    messages and their index are the same); message-compressed, split or sqlite3
    bags go through rosbags' directory reader.
    """
    if not path.is_dir():
        return path
    info = read_metadata(path)
    files = info.get("relative_file_paths") or []
    plain = info.get("storage_identifier") == "mcap" and not info.get("compression_mode")
    if plain and len(files) == 1 and (path / Path(str(files[0])).name).is_file():
        return path / Path(str(files[0])).name
    return path


@contextmanager
def open_reader(path: str | os.PathLike[str]) -> Iterator[Any]:
    """An open ``rosbags.rosbag2.Reader`` with errors turned into :class:`BagError`."""
    path = check_bag_path(path)
    rosbag2 = require("rosbags.rosbag2", purpose="reading demonstration bags")
    reader = rosbag2.Reader(_storage_file(path))
    try:
        reader.open()
    except (rosbag2.ReaderError, OSError, ValueError) as exc:
        raise BagError(f"cannot open bag {path}: {exc}") from None
    try:
        yield reader
    finally:
        reader.close()


def iter_messages(
    path: str | os.PathLike[str], *, topics: Sequence[str] | None = None
) -> Iterator[BagMessage]:
    """Stream a bag's messages in log-time order, decoded.

    Args:
        topics: only these topics (absolute names); all when ``None``.
    """
    store = typestore()
    with open_reader(path) as reader:
        wanted = [c for c in reader.connections if topics is None or c.topic in topics]
        if not wanted:
            return
        try:
            for conn, stamp, raw in reader.messages(connections=wanted):
                value = store.deserialize_cdr(raw, conn.msgtype)
                yield BagMessage(conn.topic, conn.msgtype, int(stamp), value)
        except (KeyError, ValueError, AssertionError, IndexError) as exc:
            raise BagError(f"{path}: cannot decode a message: {exc!r}") from None


def image_stamp_ns(msg: Any, log_ns: int) -> int:
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None:
        return log_ns
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return ns if ns > 0 else log_ns


def read_demonstration(path: str | os.PathLike[str]) -> Demonstration:
    """Read a bag as (frame, action) pairs by the pairing rule.

    Raises:
        BagError: the bag is unfinished, unreadable, has an unknown primitive or a
            bad image (the message names the bag and the stamp).
    """
    path = check_bag_path(path)
    facts, status = read_facts(path)
    frames: list[np.ndarray] = []
    image_stamps: list[int] = []
    commands: list[int] = []
    command_stamps: list[int] = []
    executed: list[int] = []
    for m in iter_messages(path, topics=(IMAGE, COMMAND, EXECUTED)):
        try:
            if m.topic == IMAGE:
                frames.append(image_to_rgb(m.value))
                image_stamps.append(image_stamp_ns(m.value, m.stamp_ns))
            elif m.topic == COMMAND:
                commands.append(int(string_to_primitive(m.value)))
                command_stamps.append(m.stamp_ns)
            else:
                executed.append(int(string_to_primitive(m.value)))
        except (ImageConversionError, UnknownPrimitiveError) as exc:
            raise BagError(f"{path}: {m.topic} at {m.stamp_ns} ns: {exc}") from None
    paired = pair_commands(image_stamps, command_stamps)
    keep = paired >= 0
    shapes = {f.shape for f in frames}
    if len(shapes) > 1:
        raise BagError(f"{path}: images of different sizes {sorted(shapes)}: expected one size")
    h, w = next(iter(shapes))[:2] if shapes else (0, 0)
    chosen = paired[keep]
    stacked = (
        np.stack([frames[i] for i in chosen])
        if len(chosen)
        else np.zeros((0, h, w, 3), dtype=np.uint8)
    )
    return Demonstration(
        frames=stacked,
        actions=np.asarray(commands, dtype=np.int64)[keep],
        image_stamps_ns=np.asarray(image_stamps, dtype=np.int64)[chosen]
        if len(chosen)
        else np.zeros(0, dtype=np.int64),
        command_stamps_ns=np.asarray(command_stamps, dtype=np.int64)[keep],
        facts=facts,
        dropped_commands=int((~keep).sum()),
        num_images=len(frames),
        status=status,
        path=path,
        executed=executed,
    )
