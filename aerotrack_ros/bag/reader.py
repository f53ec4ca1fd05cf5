"""Read bare ``.mcap`` files and rosbag2 MCAP directories, decoding from the schemas the bag carries.

Records are streamed in file (recorded) order with the ``mcap`` stream reader and decoded with a
rosbags typestore built from the bag's own ``ros2msg``/``ros2idl`` definitions, so vision_msgs or the
project's messages need not be installed. A damaged file yields every message read before the
damage, then raises :class:`BagError`.
"""

from __future__ import annotations

import logging
from collections.abc import Collection, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Self

import yaml
from mcap.reader import SeekingReader
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from .errors import BagError

log = logging.getLogger(__name__)

MCAP_MAGIC = b"\x89MCAP0\r\n"
_IDL_SEP = "=" * 80 + "\n"


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: topic, type, log time (ns), raw CDR bytes and the decoded message."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    msg: object | None  # None when read with decode=False


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    message_count: int | None  # None when the bag has no summary (e.g. truncated)
    msgdef: str  # the definition text recorded in the bag
    schema_encoding: str  # ros2msg / ros2idl
    message_encoding: str  # cdr


def open_bag(path: str | Path) -> BagReader:
    """Open a bare ``.mcap`` file or a rosbag2 directory (``metadata.yaml`` + ``.mcap`` files)."""
    return BagReader(path)


class BagReader:
    """Reader over one bag. ``list_topics()``, ``messages(topics)``; a context manager."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.files = _resolve_files(self.path)
        self._typestore = get_typestore(Stores.EMPTY)
        self._registered: set[str] = set()
        self._topics: dict[str, TopicInfo] | None = None
        self._complete = True  # every file had a summary
        self._read_summaries()
        if self._topics is not None and sum(t.message_count or 0 for t in self._topics.values()) == 0:
            raise BagError(f"bag {str(self.path)!r} is empty (no messages)")

    # -- metadata --------------------------------------------------------------------------------
    def _read_summaries(self) -> None:
        topics: dict[str, TopicInfo] = {}
        for f in self.files:
            try:
                with open(f, "rb") as fh:
                    summary = SeekingReader(fh, validate_crcs=False).get_summary()
            except Exception as err:  # noqa: BLE001 - damaged footer/summary: fall back to a stream scan
                log.debug("no summary in %s: %s", f, err)
                summary = None
            if summary is None:
                self._complete = False
                return
            counts = summary.statistics.channel_message_counts if summary.statistics else {}
            for cid, ch in summary.channels.items():
                info = _topic_info(ch, summary.schemas.get(ch.schema_id), counts.get(cid, 0))
                prev = topics.get(ch.topic)
                if prev is not None:
                    info = TopicInfo(info.name, info.msgtype, (prev.message_count or 0) + (info.message_count or 0),
                                     info.msgdef, info.schema_encoding, info.message_encoding)
                topics[ch.topic] = info
        self._topics = topics

    def _scan_topics(self) -> dict[str, TopicInfo]:
        """Topics seen by streaming the files (bags without a summary); stops quietly at damage."""
        topics: dict[str, TopicInfo] = {}
        schemas: dict[int, Schema] = {}
        for f in self.files:
            try:
                with open(f, "rb") as fh:
                    for rec in StreamReader(fh, record_size_limit=1 << 31).records:
                        if isinstance(rec, Schema):
                            schemas[rec.id] = rec
                        elif isinstance(rec, Channel) and rec.topic not in topics:
                            topics[rec.topic] = _topic_info(rec, schemas.get(rec.schema_id), None)
            except Exception as err:  # noqa: BLE001 - damage: keep what was found
                log.warning("bag %s is damaged (%s); topics listed up to the damage", f, _reason(err))
        return topics

    def topic_info(self) -> dict[str, TopicInfo]:
        """Topic name → :class:`TopicInfo` (type, count, recorded definition)."""
        if self._topics is None:
            self._topics = self._scan_topics()
        return dict(self._topics)

    def list_topics(self) -> dict[str, str]:
        """Topic name → message type, e.g. ``{"/camera/image_raw": "sensor_msgs/msg/Image"}``."""
        return {n: t.msgtype for n, t in self.topic_info().items()}

    def message_count(self, topic: str | None = None) -> int | None:
        """Messages in the bag (or on ``topic``); None when the bag carries no summary."""
        if not self._complete:
            return None
        infos = self.topic_info()
        if topic is not None:
            return infos[self._check_topics([topic])[0]].message_count
        return sum(t.message_count or 0 for t in infos.values())

    @property
    def typestore(self) -> Typestore:
        """Typestore holding the types decoded so far (built from the bag's definitions)."""
        return self._typestore

    def _check_topics(self, topics: Iterable[str]) -> list[str]:
        wanted = list(topics)
        known = self.topic_info()
        for t in wanted:
            if t not in known:
                have = ", ".join(f"{n} [{i.msgtype}]" for n, i in known.items()) or "none"
                raise BagError(f"topic {t!r} is not in bag {str(self.path)!r}; topics: {have}")
        return wanted

    # -- messages --------------------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | str | None = None,
                 decode: bool | Collection[str] = True) -> Iterator[BagMessage]:
        """Messages in recorded order, optionally only ``topics``.

        ``decode``: True decodes every message, False none (``msg`` is None, ``data`` has the CDR), or a
        collection of topic names to decode (the others stay raw: a message that does not decode then
        reaches its consumer instead of ending the iteration).
        """
        if isinstance(topics, str):
            topics = [topics]
        wanted = set(self._check_topics(topics)) if topics is not None else None
        if wanted is not None and self._complete:
            for t in wanted:  # an unsupported encoding is an error before the first message
                self._check_encoding(self._topics[t])  # type: ignore[index]
        n = 0
        for f in self.files:
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            try:
                with open(f, "rb") as fh:
                    for rec in StreamReader(fh, validate_crcs=True, record_size_limit=1 << 31).records:
                        if isinstance(rec, Schema):
                            schemas[rec.id] = rec
                        elif isinstance(rec, Channel):
                            channels[rec.id] = rec
                        elif isinstance(rec, Message):
                            ch = channels.get(rec.channel_id)
                            if ch is None:
                                raise _Damage(f"message on unknown channel id {rec.channel_id}")
                            if wanted is not None and ch.topic not in wanted:
                                continue
                            info = _topic_info(ch, schemas.get(ch.schema_id), None)
                            want = decode if isinstance(decode, bool) else ch.topic in decode
                            msg = self._decode(info, rec.data) if want else None
                            n += 1
                            yield BagMessage(ch.topic, info.msgtype, rec.log_time, bytes(rec.data), msg)
                        elif isinstance(rec, Footer):
                            break
            except (BagError, GeneratorExit):
                raise
            except Exception as err:  # noqa: BLE001 - any parser error past this point means a damaged file
                raise BagError(f"bag {str(f)!r} is truncated or corrupt after {n} messages: "
                               f"{_reason(err)}") from None
        if n == 0 and wanted is None:
            raise BagError(f"bag {str(self.path)!r} is empty (no messages)")

    def _check_encoding(self, info: TopicInfo) -> None:
        if info.message_encoding != "cdr":
            raise BagError(f"topic {info.name!r} uses message encoding {info.message_encoding!r}; "
                           "only 'cdr' (ROS 2) is supported")
        if info.schema_encoding not in ("ros2msg", "ros2idl"):
            raise BagError(f"topic {info.name!r} has schema encoding {info.schema_encoding!r}; "
                           "only ros2msg and ros2idl are supported")
        if not info.msgdef.strip():
            raise BagError(f"topic {info.name!r} ({info.msgtype}) carries no message definition")

    def _decode(self, info: TopicInfo, data: bytes) -> object:
        if info.msgtype not in self._registered:
            self._check_encoding(info)
            try:
                if info.schema_encoding == "ros2msg":
                    types = get_types_from_msg(info.msgdef, info.msgtype)
                else:
                    types = {}
                    parts = info.msgdef.split(_IDL_SEP)[1:] if info.msgdef.startswith(_IDL_SEP) else [info.msgdef]
                    for part in parts:
                        types.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL: ") else part))
                types = {k: v for k, v in types.items() if k not in self._typestore.fielddefs}
                self._typestore.register(types)
            except Exception as err:  # noqa: BLE001 - parser errors
                raise BagError(f"definition of {info.msgtype!r} in the bag does not parse: {_reason(err)}") from None
            self._registered.add(info.msgtype)
        try:
            return self._typestore.deserialize_cdr(data, info.msgtype)
        except Exception as err:  # noqa: BLE001 - serde errors
            raise BagError(f"cannot decode a {info.msgtype} message on {info.name!r}: {_reason(err)}") from None

    def close(self) -> None:
        """Nothing is held open between calls; kept for symmetry with the writer."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


class _Damage(Exception):
    pass


def _reason(err: BaseException) -> str:
    text = " ".join(str(err).split()) or "unexpected end of data"
    return f"{type(err).__name__}: {text}"[:200]


def _topic_info(ch: Channel, schema: Schema | None, count: int | None) -> TopicInfo:
    if schema is None:
        return TopicInfo(ch.topic, "", count, "", "", ch.message_encoding)
    return TopicInfo(ch.topic, schema.name, count, schema.data.decode("utf-8", "replace"), schema.encoding,
                     ch.message_encoding)


def _check_mcap_file(f: Path) -> None:
    if not f.is_file():
        raise BagError(f"bag file {str(f)!r} does not exist")
    with open(f, "rb") as fh:
        head = fh.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise BagError(f"{str(f)!r} is not an MCAP file (bad magic {head[:8]!r})")


def _resolve_files(path: Path) -> list[Path]:
    if not path.exists():
        raise BagError(f"bag {str(path)!r} does not exist")
    if path.is_file():
        _check_mcap_file(path)
        return [path]
    meta = path / "metadata.yaml"
    if meta.is_file():
        try:
            doc = yaml.safe_load(meta.read_text())
            info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
            if not isinstance(info, dict):
                raise BagError(f"{str(meta)!r} is not rosbag2 metadata: it holds no "
                               f"'rosbag2_bagfile_information' mapping (a {type(doc).__name__} at the top)")
            storage = info.get("storage_identifier", "mcap")
            rel = list(info.get("relative_file_paths") or [])
        except BagError:
            raise
        except Exception as err:  # noqa: BLE001 - malformed YAML / missing key
            raise BagError(f"{str(meta)!r} is not rosbag2 metadata: {_reason(err)}") from None
        if storage != "mcap":
            raise BagError(f"rosbag2 storage {storage!r} in {str(path)!r} is not supported (only mcap)")
        files = [path / r for r in rel]
    else:
        files = sorted(path.glob("*.mcap"))
        if not files:
            raise BagError(f"directory {str(path)!r} has neither metadata.yaml nor .mcap files")
    if not files:
        raise BagError(f"bag {str(path)!r} lists no files (empty bag)")
    for f in files:
        _check_mcap_file(f)
    return files
