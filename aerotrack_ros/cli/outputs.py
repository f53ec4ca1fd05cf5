"""Replay's sink: every output under a temporary name (``aerotrack_ros.outputs``), renamed on success.

The checks and the temporary-name-then-rename policy are the package's one output module,
``aerotrack_ros/outputs.py``, which every command uses.
"""

from __future__ import annotations

import logging
from array import array
from collections.abc import Mapping, Sequence
from pathlib import Path

from aerotrack_ros.bag import BagWriter
from aerotrack_ros.frames import OUTPUTS, OVERLAYS, FrameOutput, InputFrame
from aerotrack_ros.geo_frames import GEO_OUTPUTS
from aerotrack_ros.messages import MessageFactory
from aerotrack_ros.outputs import AtomicPath, OutputError, check_outputs
from aerotrack_ros.overlay import VideoSink
from aerotrack_ros.results import YtvisResults

__all__ = ["AtomicPath", "BagSink", "OutputError", "check_outputs", "check_producible", "output_topics",
           "select_topics"]
log = logging.getLogger("aerotrack_ros.replay")
MCAP_COMPRESSION, MCAP_CHUNK = "lz4", 1 << 20  # replay's output chunks


def output_topics(node_name: str = "aerotrack", extra_outputs: Mapping[str, str] | None = None) -> dict[str, str]:
    """Output key → the topic replay writes it to (the node's ``~/KEY``; ``/diagnostics`` absolute);
    ``extra_outputs`` (key → type): the geo outputs when geo.fix_topic is set."""
    return {k: (f"/{k}" if k == "diagnostics" else f"/{node_name}/{k}") for k in {**OUTPUTS, **(extra_outputs or {})}}


def select_topics(wanted: Sequence[str] | None, node_name: str = "aerotrack",
                  extra_outputs: Mapping[str, str] | None = None) -> list[str]:
    """``--topics``: output keys for the topic names (``/aerotrack/tracks``) or keys (``tracks``) given;
    every output for ``None``. An unknown name raises ``OutputError`` listing the known ones."""
    topics = output_topics(node_name, extra_outputs)
    if wanted is None:
        return list(topics)
    by_name = {**{t: k for k, t in topics.items()}, **{k: k for k in topics}}
    unknown = [w for w in wanted if w not in by_name]
    if unknown:
        raise OutputError(f"--topics: unknown output topic(s) {', '.join(map(repr, unknown))} "
                          f"(replay writes {', '.join(topics.values())})")
    chosen = {by_name[w] for w in wanted}
    return [k for k in topics if k in chosen]  # in the node's order, as the default


def check_producible(keys: Sequence[str], camera_info: bool, publish_overlay: bool, geo: bool) -> None:
    """``--topics`` naming an output this run cannot produce: one line, before anything is written."""
    topics = output_topics(extra_outputs=GEO_OUTPUTS)
    if "camera_info" in keys and not camera_info:
        raise ValueError(f"--topics: {topics['camera_info']} needs CameraInfo in the bag (camera_info_topic)")
    if not publish_overlay and any(k in keys for k in OVERLAYS):
        raise ValueError("--topics: the overlays need publish_overlay:=true")
    if not geo and any(k in keys for k in GEO_OUTPUTS):
        raise ValueError(f"--topics: {', '.join(topics[k] for k in GEO_OUTPUTS if k in keys)} need geo.fix_topic "
                         "(docs/geo.md)")


class BagSink:
    """Replay's sink: the node's topics into an MCAP (or rosbag2 directory), tracks into YouTube-VIS results,
    overlay frames into a video; all under temporary names until :meth:`close` commits them.

    ``keys`` (default every output, as a node with every topic subscribed) are the outputs written, less
    the overlays without ``publish_overlay`` and ``camera_info`` without a recorded CameraInfo topic
    (``camera_info``); ``output`` None writes no bag (only the results), ``ytvis`` None no results file."""

    def __init__(self, output: Path | None, ytvis: Path | None, results: YtvisResults, factory: MessageFactory,
                 fmt: str = "mcap", overlay_video: Path | None = None, publish_overlay: bool = True,
                 video_fps: float = 30.0, camera_info: bool = False,
                 extra_outputs: dict[str, str] | None = None, keys: Sequence[str] | None = None) -> None:
        self.results = results
        self.keep_results = ytvis is not None
        types = {**OUTPUTS, **(extra_outputs or {})}  # extra: the geo outputs when geo.fix_topic is set
        names = output_topics(extra_outputs=extra_outputs)
        self.topics = {k: names[k] for k in (keys if keys is not None else names)} if output is not None else {}
        for key in (OVERLAYS if not publish_overlay else ()) + (("camera_info",) if not camera_info else ()):
            self.topics.pop(key, None)
        self._files = [AtomicPath(p) for p in (output, ytvis, overlay_video) if p is not None]
        self._bag_file = self._files[0] if output is not None else None
        self._ytvis_file = self._files[1 if output is not None else 0] if ytvis is not None else None
        # lz4 chunks of 1 MiB: half zstd's CPU for 1.4x its size (benchmarks/bench_user_mcap.py)
        self.writer = (BagWriter(self._bag_file.tmp, fmt=fmt, typestore=factory.store, compression=MCAP_COMPRESSION,
                                 chunk_size=MCAP_CHUNK) if self._bag_file else None)
        for key, topic in self.topics.items():
            self.writer.add_topic(topic, types[key])  # type: ignore[union-attr]
        self._video_path = self._files[-1].tmp if overlay_video else None
        self._video: VideoSink | None = None
        self.video_fps = video_fps
        self.stamps = array("q")  # stamps of the processed images (8 bytes each: flat memory on long bags)

    def wants(self, key: str) -> bool:
        return key in self.topics

    def emit(self, key: str, data: bytes, frame: InputFrame, stamp_ns: int) -> None:
        if key not in self.topics:
            return
        stamp = frame.log_time_ns if frame.log_time_ns is not None else stamp_ns
        self.writer.write(self.topics[key], stamp, data)  # type: ignore[union-attr]

    def frame_done(self, frame: InputFrame, out: FrameOutput | None) -> None:
        if self.keep_results:
            self.results.add(frame.index, out.result if out else None, out.rles if out else None)
        if out is not None:
            self.stamps.append(out.result.stamp)
        if out is not None and self._video_path is not None:
            if self._video is None:
                self._video = VideoSink(str(self._video_path), self.video_fps, out.result.image_size)
            self._video.write(out.overlay())

    def close(self, commit: bool = True) -> None:
        """Close every output; with ``commit`` they are renamed into place, else removed."""
        ok = False
        try:
            if self.writer is not None:
                self.writer.close()
            if self._video is not None:
                self._video.close()
            if commit and self._ytvis_file is not None:
                with open(self._ytvis_file.tmp, "w") as fh:
                    self.results.write(fh)
            ok = commit
        finally:
            for f in self._files:
                if ok and f.tmp.exists():
                    f.commit()
                else:
                    f.discard()
