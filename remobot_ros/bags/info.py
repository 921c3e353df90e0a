"""``remobot bags info``: what a bag holds, as data and as text."""

from __future__ import annotations

import datetime as dt
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from msg_adapters import string_to_primitive
from remobot_ros.bags.facts import EpisodeFacts
from remobot_ros.bags.reader import check_bag_path, iter_messages, open_reader, read_facts
from remobot_ros.bags.reader import read_metadata as _read_metadata
from remobot_ros.bags.schema import COMMAND
from remobot_ros.errors import UnknownPrimitiveError
from remobot_ros.primitives import PRIMITIVE_NAMES


@dataclass
class TopicSummary:
    name: str
    msgtype: str
    count: int


@dataclass
class BagInfo:
    """Summary of one bag.

    Attributes:
        actions: commanded primitive name -> count (unknown names under their text).
    """

    path: Path
    storage: str
    version: int | None
    size_bytes: int
    start_ns: int
    duration_ns: int
    message_count: int
    topics: list[TopicSummary]
    facts: EpisodeFacts | None
    status: str
    chunk_compression: str = ""
    actions: dict[str, int] = field(default_factory=dict)


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _chunk_compression(path: Path, relative_files: list[str]) -> str:
    """Compression of the MCAP chunks ("zstd", "lz4", "none"; "" when not MCAP)."""
    from remobot_ros.optional import available

    files = [path] if path.is_file() else [path / f for f in relative_files]
    files = [f for f in files if f.suffix == ".mcap"]
    if not files or not available("mcap.reader"):
        return ""
    from mcap.reader import make_reader

    kinds: set[str] = set()
    for f in files:
        with f.open("rb") as stream:
            summary = make_reader(stream).get_summary()
        if summary is not None:
            kinds |= {c.compression or "none" for c in summary.chunk_indexes}
    return ",".join(sorted(kinds))


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Summarise a bag: topics and counts from its index, facts from metadata, actions."""
    path = check_bag_path(path)
    meta = _read_metadata(path)
    facts, status = read_facts(path)
    with open_reader(path) as reader:
        topics = [
            TopicSummary(name, info.msgtype or "", info.msgcount)
            for name, info in sorted(reader.topics.items())
        ]
        count = reader.message_count
        start = reader.start_time if count else 0
        duration = max(0, reader.end_time - reader.start_time - 1) if count else 0
    actions: Counter[str] = Counter()
    for m in iter_messages(path, topics=[COMMAND]):
        try:
            actions[string_to_primitive(m.value).wire_name] += 1
        except UnknownPrimitiveError:
            actions[repr(getattr(m.value, "data", m.value))] += 1
    return BagInfo(
        path=path,
        storage=str(meta.get("storage_identifier", path.suffix.lstrip("."))),
        version=meta.get("version"),
        size_bytes=_size(path),
        start_ns=start,
        duration_ns=duration,
        message_count=count,
        topics=topics,
        facts=facts,
        status=status,
        chunk_compression=_chunk_compression(path, list(meta.get("relative_file_paths", []))),
        actions=dict(actions),
    )


def _histogram(actions: dict[str, int], *, width: int = 30) -> list[str]:
    if not actions:
        return ["(no commands)"]
    order = {name: i for i, name in enumerate(PRIMITIVE_NAMES)}
    names = sorted(actions, key=lambda n: (order.get(n, len(order)), n))
    top = max(actions.values())
    pad = max(len(n) for n in names)
    return [
        f"{n:<{pad}} {actions[n]:>4} {'#' * max(1, round(width * actions[n] / top))}" for n in names
    ]


def format_info(info: BagInfo) -> str:
    """``ros2 bag info``-like text, plus episode facts and the action histogram."""
    start = dt.datetime.fromtimestamp(info.start_ns / 1e9, tz=dt.UTC)
    storage = info.storage + (
        f" ({info.chunk_compression} chunks)" if info.chunk_compression else ""
    )
    version = f", metadata v{info.version}" if info.version is not None else ""
    lines = [
        f"Bag:        {info.path}",
        f"Storage:    {storage}, {info.size_bytes / 2**20:.2f} MiB{version}",
        f"Duration:   {info.duration_ns / 1e9:.3f} s",
        f"Start:      {start:%Y-%m-%d %H:%M:%S.%f} UTC ({info.start_ns} ns)",
        f"Messages:   {info.message_count}",
    ]
    pad = max((len(t.name) for t in info.topics), default=0)
    tpad = max((len(t.msgtype) for t in info.topics), default=0)
    for i, t in enumerate(info.topics):
        label = "Topics:     " if i == 0 else " " * 12
        lines.append(f"{label}{t.name:<{pad}}  {t.msgtype:<{tpad}}  {t.count:>5}")
    if info.facts is None:
        lines.append("Episode:    (no remobot episode facts)")
    else:
        f = info.facts
        success = {True: "yes", False: "no", None: "unknown"}[f.success]
        lines.append(
            f"Episode:    task={f.task} seed={f.seed} source={f.source} "
            f"variation={f.variation} success={success} status={info.status}"
        )
        if f.extra:
            lines.append(f"Extra:      {f.extra}")
    for i, row in enumerate(_histogram(info.actions)):
        lines.append(("Actions:    " if i == 0 else " " * 12) + row)
    return "\n".join(lines)
