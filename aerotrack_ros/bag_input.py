"""A recorded bag as the input of the node's frame path: one module for aerotrack-replay, aerotrack-batch
(which runs replay) and the mask-quality harness (benchmarks/quality_harness.py).

:class:`BagInput` opens the bag once and resolves what the node would subscribe to: the image topic
(image_transport's rule, as the node), the detections topic (``recognizer.backend`` ``detections``), the
query topic, ``camera_info_topic`` and ``recognizer.label_info_topic`` when the bag has them, and the
query (given in the parameters, else the first one recorded). Offline the ``detections`` back-end
does not wait for its detections (``recognizer.wait_s`` 0): :meth:`BagInput.read` reads them
``LOOKAHEAD`` images ahead, as they are recorded just after their image.

:meth:`BagInput.read` is the bag loop: every image becomes an :class:`InputFrame` (its index = the
YouTube-VIS frame slot); a recorded query or CameraInfo message is staged on the next recorded image
(it applies from that image on, whatever runs ahead in the pipeline); a malformed detections or query
message is skipped and counted, as the node does; at the end (also after a stop) the frames already
read are processed.
"""

from __future__ import annotations

import logging
from array import array
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aerotrack_ros.bag import BagError, detections_from_msg, open_bag
from aerotrack_ros.bag.convert import detections_from_cdr
from aerotrack_ros.bag.names import CAMERA_INFO_TYPE, IMAGE_TYPES, STRING_TYPE
from aerotrack_ros.core.recognizer import parse_query
from aerotrack_ros.frames import FrameProcessor, InputFrame
from aerotrack_ros.params import Settings, resolve, resolve_topic
from aerotrack_ros.transport import recorded_image_topic

log = logging.getLogger("aerotrack_ros.replay")

LOOKAHEAD = 8  # images held back so that their detections, recorded just after them, are in


def offline_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """The parameters as replay runs them: the ``detections`` back-end does not wait (the lookahead has
    read the detections near each frame)."""
    out = dict(params)
    if out.get("recognizer.backend", "detections") == "detections":
        out["recognizer.wait_s"] = 0.0
    return out


def pick_image_topic(topics: dict[str, str], wanted: str, transport: str = "auto") -> str:
    """The recorded topic the node would read for ``image_topic`` / ``image_transport``; BagError if none."""
    name = resolve_topic(wanted)  # offline, relative names resolve at the root namespace
    try:
        found = recorded_image_topic(topics, name, transport)  # image_transport's rule, as the node
    except ValueError as exc:
        raise BagError(str(exc)) from None
    if found is not None:
        return found
    images = [t for t, ty in topics.items() if ty in IMAGE_TYPES]
    have = ", ".join(f"{t} [{ty}]" for t, ty in topics.items()) or "none"
    hint = f"; set -p image_topic:={images[0]}" if images else ""
    raise BagError(f"image topic {wanted!r} is not in the bag{hint} (topics: {have})")


@dataclass
class ReadStats:
    """What :meth:`BagInput.read` saw besides the frames it handed on."""

    frames_in: int = 0
    detections_msgs: int = 0
    det_stamps: array = field(default_factory=lambda: array("q"))  # compact: 8 bytes a stamp
    error: str = ""  # the bag is damaged: everything before the damage was read


@dataclass
class BagInput:
    """One opened bag with the topics and the query of a replay (see the module doc)."""

    path: str
    reader: Any
    topics: dict[str, str]
    params: dict[str, Any]  # offline_params of the given ones, plus the recorded query when none was given
    settings: Settings
    image_topic: str
    query_topic: str
    det_topic: str | None = None  # the detections back-end's topic (None: another back-end)
    cam_topic: str | None = None  # camera_info_topic, when the bag has it as CameraInfo
    label_topic: str | None = None  # recognizer.label_info_topic, when the detections back-end reads it and it is there
    query: str = ""
    query_source: str = ""  # "given" or "recorded on TOPIC"

    @property
    def query_given(self) -> bool:
        """The query came from the parameters: recorded query messages are not applied."""
        return self.query_source == "given"

    @classmethod
    def open(cls, path: str | Path, params: Mapping[str, Any] | None = None) -> BagInput:
        """Open ``path`` and resolve its topics and query; BagError / ValueError (one line) when it cannot run."""
        params = offline_params(params or {})
        settings = resolve(params)
        reader = open_bag(path)
        topics = reader.list_topics()
        node, rec = settings.node, settings.recognizer_params
        image_topic = pick_image_topic(topics, node["image_topic"], node["image_transport"])
        query_topic = resolve_topic(node["query_topic"])
        det_topic = resolve_topic(rec["detections_topic"]) if settings.recognizer_backend == "detections" else None
        cam_topic = resolve_topic(node["camera_info_topic"]) if node["camera_info_topic"] else None
        cam_topic = cam_topic if cam_topic and topics.get(cam_topic) == CAMERA_INFO_TYPE else None
        if det_topic is not None and det_topic not in topics:
            raise BagError(f"detections topic {det_topic!r} is not in the bag (topics: {', '.join(topics)}); "
                           "set -p recognizer.detections_topic:=... or another recognizer.backend")
        label = str(rec.get("label_info_topic", "")) if det_topic else ""
        label_topic = resolve_topic(label) if label else None
        label_topic = label_topic if label_topic in topics else None
        query, source = "", ""
        if settings.engine.query.strip(" ,"):
            query, source = settings.engine.query, "given"
        elif query_topic in topics and topics[query_topic] != STRING_TYPE:
            raise ValueError(f"the query topic {query_topic} in the bag is {topics[query_topic]}, not "
                             f"{STRING_TYPE}; pass -p query:='car, person'")
        elif query_topic in topics:
            first = next(iter(reader.messages([query_topic])), None)
            if first is not None:
                params["query"] = query = str(first.msg.data)
                settings, source = resolve(params), f"recorded on {query_topic}"
        if not settings.engine.query.strip(" ,"):
            raise ValueError(f"no query: pass -p query:='car, person' (the bag has no {query_topic} message)")
        return cls(str(path), reader, topics, params, settings, image_topic, query_topic, det_topic, cam_topic,
                   label_topic, query, source)

    def apply_first_label_info(self, recognizer: Any) -> None:
        """The bag's first LabelInfo applies from the start, as the live node receives a transient-local map
        when it subscribes (before the detections); later ones apply in recorded order (:meth:`read`)."""
        if self.label_topic is None:
            name = self.settings.recognizer_params.get("label_info_topic")
            if self.det_topic and name:
                log.warning("recognizer.label_info_topic %r is not in the bag: no class map from it", name)
            return
        first = next(iter(self.reader.messages([self.label_topic])), None)
        if first is not None:
            recognizer.set_label_info(first.msg)

    def frame_rate(self, default: float = 30.0) -> float:
        """Images per second from the first two recording times (``default`` with fewer than two)."""
        t = [m.log_time_ns for _, m in zip(range(2), self.reader.messages([self.image_topic], decode=False))]
        return 1e9 / (t[1] - t[0]) if len(t) == 2 and t[1] > t[0] else default

    def image_count(self) -> int:
        return self.reader.message_count(self.image_topic)

    def read(self, proc: FrameProcessor, process: Callable[[InputFrame], Any], *, results: Any = None,
             geo: Any = None, stop: Callable[[], bool] = lambda: False, max_frames: int = 0,
             on_detections: Callable[[int, list], None] | None = None) -> ReadStats:
        """The bag loop: ``process(frame)`` for every image, in order, LOOKAHEAD images behind the reading.

        ``proc``: its recognizer gets the detections, its counters the inputs; ``results`` (YtvisResults)
        gets the phrases of recorded queries; ``geo`` (geo_frames.ReplayGeo) holds frames until their
        poses are in; ``stop()`` is asked before each message; ``on_detections(stamp, detections)`` sees
        every detections message read."""
        stats = ReadStats()
        recognizer, counters, store = proc.pipeline.recognizer, proc.counters, proc.factory.store
        det_topic, cam_topic, label_topic = self.det_topic, self.cam_topic, self.label_topic
        query_topic = None if self.query_given else self.query_topic
        pending: deque[InputFrame] = deque()
        next_settings: dict[str, Any] = {}

        def emit(frame: InputFrame) -> None:
            if geo is not None:
                geo.resolve(frame)
            process(frame)

        wanted = [t for t in (self.image_topic, det_topic, query_topic, cam_topic, label_topic,
                              *(geo.by_topic if geo else ())) if t]
        # detections decoded here (a malformed one is skipped and counted, as the node does), unless the bag's
        # own definition is needed
        decode = {t for t in (query_topic, label_topic) if t} | (
            {det_topic} if det_topic and self.topics.get(det_topic) not in store.fielddefs else set())
        try:
            for m in self.reader.messages([t for t in wanted if t in self.topics], decode=decode):
                if stop():
                    break
                if geo is not None and geo.feed(m.topic, m.data):  # frames held for their poses may go
                    while len(pending) > LOOKAHEAD and geo.ready(pending[0], m.log_time_ns, len(pending) - LOOKAHEAD):
                        emit(pending.popleft())
                    continue
                if m.topic == label_topic:  # a later class map (the first was read up front)
                    recognizer.set_label_info(m.msg)
                elif m.topic == det_topic:
                    try:
                        stamp, dets = (detections_from_msg(m.msg) if m.msg is not None  # the bag's own type
                                       else detections_from_cdr(m.data, m.msgtype, store))
                    except Exception as exc:  # noqa: BLE001 - one bad message is skipped, not fatal
                        counters.skip_input("bad_detections")
                        proc.first_skip = proc.first_skip or f"detections message skipped: {exc}"
                        log.warning("detections message skipped: %s", exc)
                        continue
                    recognizer.add(stamp, dets)
                    if on_detections is not None:
                        on_detections(stamp, dets)
                    stats.det_stamps.append(stamp)
                    stats.detections_msgs += 1
                elif m.topic == cam_topic:  # re-published with the next image's header, as the node does
                    next_settings["camera_info"] = m.data
                elif m.topic == query_topic and m.msgtype != STRING_TYPE:
                    counters.skip_input("bad_query")
                    log.warning("ignoring a %s message on the query topic %s (not std_msgs/msg/String)",
                                m.msgtype, query_topic)
                elif m.topic == query_topic:
                    try:  # from the next recorded image on, whatever runs ahead in the pipeline
                        phrases = parse_query(str(m.msg.data))
                        if results is not None:
                            results.add_phrases(phrases)
                        next_settings["query"] = str(m.msg.data)
                    except ValueError as exc:
                        counters.skip_input("bad_query")
                        log.warning("ignoring query message: %s", exc)
                else:
                    if max_frames and stats.frames_in >= max_frames:
                        break
                    counters.image_in()
                    pending.append(InputFrame(m.data, m.msgtype, log_time_ns=m.log_time_ns, index=stats.frames_in,
                                              settings=dict(next_settings) or None))
                    next_settings.clear()
                    stats.frames_in += 1
                    while len(pending) > LOOKAHEAD and (geo is None or geo.ready(
                            pending[0], m.log_time_ns, len(pending) - LOOKAHEAD)):
                        emit(pending.popleft())
        except BagError as exc:
            stats.error = str(exc)
        while pending:  # also after a stop: the (at most LOOKAHEAD) frames already read are finished
            emit(pending.popleft())
        return stats
