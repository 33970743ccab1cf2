"""Writing rosbag2 directories (``metadata.yaml`` + one ``.mcap``) from serialized messages.

The payloads are written exactly as received (CDR); each topic's message definition (the
``ros2msg`` text with its dependencies) and RIHS01 type hash come from the ROS 2 Jazzy typestore
of ``rosbags``, so ``ros2 bag info``, Foxglove, ``rosbags`` and the ``mcap`` reader can all open
the result. Messages go into zstd-compressed MCAP chunks as they arrive; ``metadata.yaml`` and
the MCAP summary are written on :meth:`BagWriter.close`.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import (
    CompressionFormat,
    CompressionMode,
    StoragePlugin,
    Writer,
    WriterError,
)
from rosbags.typesys import Stores, get_typestore


class BagWriteError(RuntimeError):
    """The bag cannot be created or written."""


@dataclass
class TopicCounts:
    """Messages handed to the writer for one topic, and how many it wrote."""

    msgtype: str
    received: int = 0
    written: int = 0


class BagWriter:
    """A rosbag2 MCAP writer keyed by topic name; use as a context manager or call close()."""

    def __init__(self, path: Path, *, compression: str = "zstd", overwrite: bool = False) -> None:
        if path.exists():
            if not overwrite:
                raise BagWriteError(f"bag output {path} already exists (set overwrite to replace it)")
            shutil.rmtree(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compression == "zstd":
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        elif compression != "none":
            raise BagWriteError(f"unknown compression {compression!r}; expected none or zstd")
        try:
            self._writer.open()
        except WriterError as exc:
            raise BagWriteError(f"cannot create bag {path}: {exc}") from exc
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, TopicCounts] = {}
        self._closed = False

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def knows_type(self, msgtype: str) -> bool:
        return msgtype in self._typestore.fielddefs

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = ()) -> None:
        """Declare a topic before its first message.

        Raises:
            BagWriteError: for a type the ROS 2 Jazzy typestore does not know.
        """
        if not self.knows_type(msgtype):
            raise BagWriteError(f"{topic}: no message definition for {msgtype} in the ROS 2 Jazzy typestore")
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self._typestore, offered_qos_profiles=list(qos))
        self.counts[topic] = TopicCounts(msgtype)

    def write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        counts = self.counts[topic]
        counts.received += 1
        self._writer.write(self._connections[topic], log_time_ns, data)
        counts.written += 1

    def close(self) -> None:
        """Finish the MCAP summary and write ``metadata.yaml``; safe to call twice."""
        if not self._closed:
            self._closed = True
            self._writer.close()
