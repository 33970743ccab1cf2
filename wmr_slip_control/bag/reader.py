"""Reading recorded runs: a rosbag2 directory (MCAP or sqlite3 storage) or a bare ``.mcap``.

What is readable is read; what is not is reported, never raised as a traceback:

* a directory without (or with an unreadable) ``metadata.yaml`` — a recorder that crashed —
  is read from its ``.mcap`` files, with a warning;
* a truncated or unindexed MCAP (no summary or footer) is scanned chunk by chunk up to the
  first unreadable record, with a warning saying how many messages were recovered;
* a file that is not an MCAP at all, a missing path or an unknown message type raises
  :class:`BagReadError` with one line.

Messages are deserialised with the ROS 2 Jazzy typestore of ``rosbags``; types it does not know
are registered from the bag's own ``ros2msg`` schemas.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

import yaml
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from rosbags.interfaces import MessageDefinitionFormat, Qos
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

MCAP_MAGIC = b"\x89MCAP0\r\n"


class BagReadError(RuntimeError):
    """A bag that cannot be read at all; the message is one line."""


@dataclass
class TopicInfo:
    """A topic found in the bag: message type, the number of messages read, and whether it was
    offered transient-local (``None`` when the bag does not say)."""

    msgtype: str
    count: int = 0
    latched: bool | None = None


def offered_latched(profiles: Any) -> bool | None:
    """Whether any recorded offered QoS profile was transient-local: rosbags ``Qos`` records, or
    the YAML text of MCAP channel metadata; ``None`` when the profiles say nothing."""
    if isinstance(profiles, str):
        try:
            profiles = yaml.safe_load(profiles)
        except yaml.YAMLError:
            return None
    if not isinstance(profiles, list):
        return None
    known = False
    for profile in profiles:
        if isinstance(profile, Qos):
            durability: Any = profile.durability.name
        elif isinstance(profile, dict) and "durability" in profile:
            durability = profile["durability"]
        else:
            continue
        known = True
        # rmw_qos_durability_policy_e: 1 is TRANSIENT_LOCAL (older metadata writes the enum value).
        if str(durability).strip().lower() in ("transient_local", "1"):
            return True
    return False if known else None


@dataclass
class RawMessage:
    """One recorded message; ``sequence`` is its position in the bag's storage order (over all
    topics), which breaks ties between equal log times in the order the recorder wrote them."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    sequence: int = 0


@dataclass
class BagContents:
    """Every message of the requested topics, grouped by topic in log-time order."""

    path: Path
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    messages: dict[str, list[RawMessage]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    schemas: dict[str, str] = field(default_factory=dict)
    count: int = 0

    def in_order(self) -> list[RawMessage]:
        """Every message in log-time order, equal log times in storage order."""
        return sorted((m for found in self.messages.values() for m in found),
                      key=lambda m: (m.log_time_ns, m.sequence))


def bag_files(path: Path, warnings: list[str]) -> tuple[list[Path], str]:
    """The storage files of a bag and its storage identifier."""
    if not path.exists():
        raise BagReadError(f"{path}: no such file or directory")
    if path.is_file():
        if path.suffix == ".db3":
            return [path], "sqlite3"
        return [path], "mcap"
    metadata = path / "metadata.yaml"
    if metadata.is_file():
        try:
            info = yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]
            storage = info.get("storage_identifier", "mcap")
            files = [path / name for name in info["relative_file_paths"]]
            present = [f for f in files if f.is_file()]
            for missing in sorted(set(files) - set(present)):
                warnings.append(f"{path}: {missing.name} is listed in metadata.yaml but missing")
            if present:
                return present, storage
        except (yaml.YAMLError, UnicodeDecodeError, OSError, KeyError, TypeError, AttributeError):
            warnings.append(f"{path}: metadata.yaml is unreadable; reading the storage files directly")
    else:
        warnings.append(f"{path}: no metadata.yaml (the recorder did not finish); reading the .mcap files")
    files = sorted(path.glob("*.mcap"))
    if files:
        return files, "mcap"
    db3 = sorted(path.glob("*.db3"))
    if db3:
        return db3, "sqlite3"
    raise BagReadError(f"{path}: no .mcap or .db3 file in the bag directory")


def _scan_mcap(file: Path, topics: set[str] | None, contents: BagContents) -> None:
    with file.open("rb") as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagReadError(f"{file}: not an MCAP file (bad magic bytes)")
        stream.seek(0)
        indexed = BagContents(file)
        try:
            reader = SeekingReader(stream)
            if reader.get_summary() is None:
                raise McapError("no summary section")
            _collect(reader.iter_messages(topics=topics, log_time_order=False), indexed)
            _merge(indexed, contents)
            return
        except Exception:  # noqa: BLE001 - damaged data raises anything from the parsers; scan instead
            pass
        stream.seek(0)
        scanned = BagContents(file)
        try:
            _collect(NonSeekingReader(stream).iter_messages(topics=topics, log_time_order=False), scanned)
            contents.warnings.append(f"{file}: not indexed (no summary); read by scanning")
        except Exception as exc:  # noqa: BLE001 - see above: the first unreadable record ends the scan
            recovered = sum(len(v) for v in scanned.messages.values())
            contents.warnings.append(f"{file}: truncated or damaged ({type(exc).__name__}); "
                                     f"read the {recovered} messages before the damage")
        _merge(scanned, contents)


def _merge(part: BagContents, contents: BagContents) -> None:
    for topic, info in part.topics.items():
        contents.topics.setdefault(topic, TopicInfo(info.msgtype, latched=info.latched)).count += info.count
    for topic, messages in part.messages.items():
        for message in messages:
            message.sequence += contents.count
        contents.messages.setdefault(topic, []).extend(messages)
    contents.schemas.update(part.schemas)
    contents.count += part.count


def _collect(records: Iterable[tuple[Any, Any, Any]], contents: BagContents) -> None:
    for schema, channel, message in records:
        msgtype = schema.name if schema is not None else channel.schema_id
        if schema is not None and schema.encoding == "ros2msg":
            contents.schemas.setdefault(schema.name, schema.data.decode())
        info = contents.topics.get(channel.topic)
        if info is None:
            info = contents.topics[channel.topic] = TopicInfo(
                str(msgtype), latched=offered_latched(channel.metadata.get("offered_qos_profiles")))
        info.count += 1
        contents.messages.setdefault(channel.topic, []).append(
            RawMessage(channel.topic, str(msgtype), message.log_time, message.data, contents.count))
        contents.count += 1


def _read_rosbag2(directory: Path, topics: set[str] | None, contents: BagContents) -> None:
    """The fast path for a complete bag: rosbags' own reader (MCAP or sqlite3 storage)."""
    with Reader(directory) as reader:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        for connection in connections:
            contents.topics.setdefault(connection.topic, TopicInfo(
                connection.msgtype, latched=offered_latched(getattr(connection.ext, "offered_qos_profiles", None))))
            if connection.msgdef.format == MessageDefinitionFormat.MSG and connection.msgdef.data:
                contents.schemas.setdefault(connection.msgtype, connection.msgdef.data)
        # rosbags returns log-time order with equal times in file order: the storage order.
        for connection, timestamp, data in reader.messages(connections=connections):
            contents.topics[connection.topic].count += 1
            contents.messages.setdefault(connection.topic, []).append(
                RawMessage(connection.topic, connection.msgtype, timestamp, bytes(data), contents.count))
            contents.count += 1


def read_bag(path: Path, topics: Iterable[str] | None = None) -> BagContents:
    """All messages of ``topics`` (every topic if None) in the bag at ``path``.

    Raises:
        BagReadError: the path holds nothing readable.
    """
    wanted = set(topics) if topics is not None else None
    contents = BagContents(path)
    files, storage = bag_files(path, contents.warnings)
    if path.is_dir() and not contents.warnings:
        try:
            _read_rosbag2(path, wanted, contents)
            return contents
        except Exception as exc:  # noqa: BLE001 - any failure of the fast path falls back to a scan
            if storage != "mcap":
                raise BagReadError(f"{path}: {exc}") from None
            contents = BagContents(path, warnings=[f"{path}: {str(exc).rstrip('.')}; scanning the MCAP data"])
    if storage == "sqlite3":
        raise BagReadError(f"{path}: a sqlite3 bag needs its metadata.yaml (use a rosbag2 directory)")
    if storage != "mcap":
        raise BagReadError(f"{path}: unsupported storage {storage!r} (expected mcap or sqlite3)")
    for file in files:
        _scan_mcap(file, wanted, contents)
    # Files and chunks need not be in time order; rosbags' reader returns log-time order.
    for messages in contents.messages.values():
        messages.sort(key=lambda m: (m.log_time_ns, m.sequence))
    return contents


class Deserializer:
    """CDR to message objects with the Jazzy typestore, extended by the bag's own schemas."""

    def __init__(self, schemas: dict[str, str] | None = None) -> None:
        self._store = get_typestore(Stores.ROS2_JAZZY)
        for name, text in (schemas or {}).items():
            if name not in self._store.fielddefs:
                try:
                    self._store.register(get_types_from_msg(text.split("\n====")[0], name))
                except Exception:  # noqa: BLE001 - an unparsable schema only matters if its topic is read
                    continue

    def __call__(self, message: RawMessage) -> Any:
        try:
            return self._store.deserialize_cdr(message.data, message.msgtype)
        except KeyError:
            raise BagReadError(f"{message.topic}: unknown message type {message.msgtype}") from None

    def all(self, messages: Iterable[RawMessage]) -> Iterator[Any]:
        for message in messages:
            yield self(message)
