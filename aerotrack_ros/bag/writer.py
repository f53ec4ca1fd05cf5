"""rosbag2-compatible MCAP writer: a bare ``.mcap`` file or a rosbag2 directory (metadata.yaml, v9).

Messages are serialised with a rosbags typestore (CDR bytes identical to rclpy's); custom types are
registered from their .msg texts, so no interface package has to be built or installed.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Self

from mcap.writer import CompressionType
from mcap.writer import Writer as McapFileWriter
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Rosbag2Writer
from rosbags.typesys.store import Typestore

from ..outputs import MARK_KEY, is_own_bag
from .errors import BagError
from .msgdefs import jazzy_typestore, register_msgdefs

log = logging.getLogger(__name__)

FORMATS = ("mcap", "rosbag2")
# What rosbag2 records for a default reliable, volatile publisher (keeps `ros2 bag info/play` happy).
DEFAULT_QOS_YAML = (
    "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n"
    "  deadline:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  avoid_ros_namespace_conventions: false\n"
)


@dataclass
class _Topic:
    name: str
    msgtype: str
    handle: object  # mcap channel id (int) or rosbags Connection
    count: int = 0


class BagWriter:
    """Write messages of any (standard or custom) type to ``path``.

    ``fmt="mcap"``: one bare ``.mcap`` file at ``path``; ``fmt="rosbag2"``: a rosbag2 directory at
    ``path`` holding ``<name>.mcap`` and ``metadata.yaml`` (rosbags Writer, version 9).
    ``compression``/``chunk_size`` apply to the bare MCAP (chunks of about ``chunk_size`` bytes).
    Usable as a context manager; ``close()`` is idempotent.
    """

    def __init__(self, path: str | Path, fmt: str = "mcap", typestore: Typestore | None = None,
                 compression: str = "zstd", overwrite: bool = False, chunk_size: int = 1024 * 1024) -> None:
        if fmt not in FORMATS:
            raise BagError(f"unknown bag format {fmt!r} (use one of {', '.join(FORMATS)})")
        if compression not in ("zstd", "lz4", "none"):
            raise BagError(f"unknown compression {compression!r} (use zstd, lz4 or none)")
        self.path = Path(path)
        self.fmt = fmt
        self.typestore = typestore if typestore is not None else jazzy_typestore()
        self._topics: dict[str, _Topic] = {}
        self._closed = False
        if self.path.exists():
            if not overwrite:
                raise BagError(f"output {str(self.path)!r} exists already (not overwriting)")
            _remove(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if fmt == "mcap":
            self._fh = open(self.path, "wb")  # noqa: SIM115 - closed in close()
            ctype = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
            self._mcap = McapFileWriter(self._fh, compression=ctype[compression], chunk_size=chunk_size)
            self._mcap.start(profile="ros2", library="aerotrack_ros")
            self._schemas: dict[str, int] = {}
        else:
            self._bag = Rosbag2Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self._bag.set_custom_data(MARK_KEY, "1")  # "this project wrote it": a later run may replace it
            self._bag.open()

    # -- types ---------------------------------------------------------------------------------
    def register_types(self, defs: Mapping[str, str]) -> None:
        """Register custom message types from ``{"pkg/msg/Name": ".msg text"}`` (dependencies too)."""
        try:
            register_msgdefs(self.typestore, defs)
        except ValueError as err:
            raise BagError(str(err)) from None

    def msg_class(self, msgtype: str) -> type:
        """The rosbags dataclass for ``msgtype`` (construct messages with it, then ``write``)."""
        try:
            return self.typestore.types[msgtype]
        except KeyError:
            raise BagError(f"message type {msgtype!r} is not registered") from None

    # -- topics --------------------------------------------------------------------------------
    def add_topic(self, name: str, msgtype: str, msgdef: str | Mapping[str, str] | None = None) -> None:
        """Declare topic ``name`` of ``msgtype``.

        ``msgdef``: None for a type the typestore knows (ROS 2 Jazzy standard types, vision_msgs),
        the .msg text of ``msgtype`` (a full rosbag2-style concatenated definition with ``MSG:``
        sections also works), or a mapping ``{msgtype: text, dependency: text, ...}``.
        """
        if self._closed:
            raise BagError(f"bag {str(self.path)!r} is closed")
        if not name.startswith("/"):
            raise BagError(f"topic name must start with '/', got {name!r}")
        if name in self._topics:
            raise BagError(f"topic {name!r} added twice")
        if msgdef is not None:
            self.register_types({msgtype: msgdef} if isinstance(msgdef, str) else msgdef)
        if msgtype not in self.typestore.fielddefs:
            raise BagError(f"message type {msgtype!r} is unknown: pass its .msg text as msgdef")
        if self.fmt == "mcap":
            if msgtype not in self._schemas:
                text, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
                self._schemas[msgtype] = self._mcap.register_schema(msgtype, "ros2msg", text.encode())
            handle: object = self._mcap.register_channel(
                name, "cdr", self._schemas[msgtype], metadata={"offered_qos_profiles": DEFAULT_QOS_YAML})
        else:
            handle = self._bag.add_connection(name, msgtype, typestore=self.typestore)
        self._topics[name] = _Topic(name, msgtype, handle)

    def write(self, topic: str, stamp_ns: int, msg: object) -> None:
        """Write ``msg`` (a typestore message object or already-serialised CDR bytes) at ``stamp_ns``."""
        if self._closed:
            raise BagError(f"bag {str(self.path)!r} is closed")
        t = self._topics.get(topic)
        if t is None:
            raise BagError(f"topic {topic!r} was not added (added: {', '.join(self._topics) or 'none'})")
        stamp_ns = int(stamp_ns)
        if stamp_ns < 0:
            raise BagError(f"stamp_ns must be >= 0, got {stamp_ns}")
        if isinstance(msg, (bytes, bytearray, memoryview)):
            data = bytes(msg)
        else:
            try:
                data = bytes(self.typestore.serialize_cdr(msg, t.msgtype))
            except Exception as err:  # noqa: BLE001 - rosbags serialiser errors are not one class
                raise BagError(f"cannot serialise message for {topic!r} as {t.msgtype}: {err}") from None
        if self.fmt == "mcap":
            self._mcap.add_message(t.handle, log_time=stamp_ns, data=data, publish_time=stamp_ns,
                                   sequence=t.count)
        else:
            self._bag.write(t.handle, stamp_ns, data)
        t.count += 1

    @property
    def topics(self) -> dict[str, str]:
        """Declared topics: name → message type."""
        return {n: t.msgtype for n, t in self._topics.items()}

    def close(self) -> None:
        """Finish the file (summary, index, metadata.yaml). Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        if self.fmt == "mcap":
            self._mcap.finish()
            self._fh.close()
        else:
            self._bag.close()
        log.info("wrote %s (%s): %s", self.path, self.fmt,
                 ", ".join(f"{t.name}={t.count}" for t in self._topics.values()))

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _remove(path: Path) -> None:
    """Delete an earlier output: a file, or a folder only when it is a bag this project wrote (or empty)."""
    if path.is_dir() and not path.is_symlink():
        if any(path.iterdir()) and not is_own_bag(path):
            raise BagError(f"refusing to overwrite directory {str(path)!r}: it is not a bag written by aerotrack_ros")
        shutil.rmtree(path)
    else:
        path.unlink()
