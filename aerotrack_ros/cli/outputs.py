"""Replay's sink: every output under a temporary name (``aerotrack_ros.outputs``), renamed on success.

The checks and the temporary-name-then-rename policy are the package's one output module,
``aerotrack_ros/outputs.py``, which every command uses.
"""

from __future__ import annotations

import logging
from array import array
from pathlib import Path

from aerotrack_ros.bag import BagWriter
from aerotrack_ros.frames import OUTPUTS, OVERLAYS, FrameOutput, InputFrame
from aerotrack_ros.messages import MessageFactory
from aerotrack_ros.outputs import AtomicPath, OutputError, check_outputs
from aerotrack_ros.overlay import VideoSink
from aerotrack_ros.results import YtvisResults

__all__ = ["AtomicPath", "BagSink", "OutputError", "check_outputs"]
log = logging.getLogger("aerotrack_ros.replay")


class BagSink:
    """Replay's sink: the node's topics into an MCAP (or rosbag2 directory), tracks into YouTube-VIS results,
    overlay frames into a video; all under temporary names until :meth:`close` commits them.

    Every output of the node is written (replay "subscribes" to all), except the overlays without
    ``publish_overlay`` and ``camera_info`` without a recorded CameraInfo topic (``camera_info``)."""

    def __init__(self, output: Path, ytvis: Path, results: YtvisResults, factory: MessageFactory,
                 fmt: str = "mcap", overlay_video: Path | None = None, publish_overlay: bool = True,
                 node_name: str = "aerotrack", video_fps: float = 30.0, camera_info: bool = False,
                 extra_outputs: dict[str, str] | None = None) -> None:
        self.results = results
        types = {**OUTPUTS, **(extra_outputs or {})}  # extra: the geo outputs when geo.fix_topic is set
        self.topics = {k: (f"/{k}" if k == "diagnostics" else f"/{node_name}/{k}") for k in types}
        for key in (OVERLAYS if not publish_overlay else ()) + (("camera_info",) if not camera_info else ()):
            del self.topics[key]
        self._files = [AtomicPath(output), AtomicPath(ytvis)] + ([AtomicPath(overlay_video)] if overlay_video else [])
        self.writer = BagWriter(self._files[0].tmp, fmt=fmt, typestore=factory.store)
        for key, topic in self.topics.items():
            self.writer.add_topic(topic, types[key])
        self._video_path = self._files[2].tmp if overlay_video else None
        self._video: VideoSink | None = None
        self.video_fps = video_fps
        self.written = {k: 0 for k in self.topics}
        self.stamps = array("q")  # stamps of the processed images (8 bytes each: flat memory on long bags)

    def wants(self, key: str) -> bool:
        return key in self.topics

    def emit(self, key: str, data: bytes, frame: InputFrame, stamp_ns: int) -> None:
        self.writer.write(self.topics[key], frame.log_time_ns if frame.log_time_ns is not None else stamp_ns, data)
        self.written[key] += 1

    def frame_done(self, frame: InputFrame, out: FrameOutput | None) -> None:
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
            self.writer.close()
            if self._video is not None:
                self._video.close()
            if commit:
                with open(self._files[1].tmp, "w") as fh:
                    self.results.write(fh)
            ok = commit
        finally:
            for f in self._files:
                if ok and f.tmp.exists():
                    f.commit()
                else:
                    f.discard()
