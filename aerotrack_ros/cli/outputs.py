"""Replay's outputs: checked before anything is written, written under temporary names, renamed on success.

- An output that is, contains or lies inside an input is refused before anything is opened.
- Every output's directory must be writable (checked up front, so a run never fails at the end).
- Each output is written to a hidden temporary name beside its final name and renamed into place
  when it was closed as a valid file; a crash or an error leaves a previous good output untouched
  (a killed run leaves at most a hidden ``.NAME.aerotrack-tmp-PID`` file, removed by the next run).
"""

from __future__ import annotations

import logging
import os
import shutil
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from aerotrack_ros.bag import BagWriter
from aerotrack_ros.frames import OUTPUTS, OVERLAYS, FrameOutput, InputFrame
from aerotrack_ros.messages import MessageFactory
from aerotrack_ros.overlay import VideoSink
from aerotrack_ros.results import YtvisResults

log = logging.getLogger("aerotrack_ros.replay")
TMP_TAG = ".aerotrack-tmp-"


class OutputError(ValueError):
    """An output path that cannot be used (refused before anything is written)."""


def _inside(a: Path, b: Path) -> bool:
    """``a`` equals ``b`` or lies inside it."""
    return a == b or b in a.parents


def check_outputs(inputs: Sequence[Path], outputs: dict[str, Path], dir_outputs: Sequence[str] = ()) -> None:
    """Refuse outputs that are, contain or lie inside an input, that repeat, or that cannot be written.

    ``outputs``: option name → path; ``dir_outputs``: the options whose output is a directory.
    """
    ins = [Path(os.path.realpath(p)) for p in inputs]
    seen: dict[Path, str] = {}
    for opt, path in outputs.items():
        out = Path(os.path.realpath(path))
        for inp in ins:
            if _inside(out, inp) or _inside(inp, out):
                what = "is" if out == inp else ("lies inside" if _inside(out, inp) else "contains")
                raise OutputError(f"{opt} {str(path)!r} {what} the input {str(inp)!r}; refusing to overwrite input")
        if out in seen:
            raise OutputError(f"{opt} and {seen[out]} are the same file {str(path)!r}")
        seen[out] = opt
        if out.exists() and out.is_dir() != (opt in dir_outputs):
            kind = "a directory" if out.is_dir() else "a file"
            raise OutputError(f"{opt} {str(path)!r} exists and is {kind}")
        if out.exists() and out.is_dir() and any(c.suffix not in (".mcap", ".yaml") for c in out.iterdir()):
            raise OutputError(f"{opt} {str(path)!r} is a directory holding more than a bag; refusing to replace it")
        parent = out.parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"{opt} {str(path)!r}: directory {str(parent)!r} is not writable")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass
class AtomicPath:
    """Write ``final`` as ``.NAME.aerotrack-tmp-PID/NAME`` beside it; :meth:`commit` renames it into place
    (a rosbag2 directory too: the old one is swapped out, then removed), :meth:`discard` removes it."""

    final: Path
    tmp: Path = field(init=False)

    def __post_init__(self) -> None:
        self.final = Path(self.final)
        parent = self.final.parent
        parent.mkdir(parents=True, exist_ok=True)
        for stale in parent.glob(f".{self.final.name}{TMP_TAG}*"):  # left by a killed run
            pid = stale.name.rsplit("-", 1)[-1]
            if pid.isdigit() and not _alive(int(pid)):
                _remove(stale)
        self._root = parent / f".{self.final.name}{TMP_TAG}{os.getpid()}"
        _remove(self._root)
        self._root.mkdir()
        self.tmp = self._root / self.final.name

    def commit(self) -> None:
        if self.final.is_dir() and not self.final.is_symlink():  # swap the old directory out first
            old = self._root / (self.final.name + ".old")
            os.replace(self.final, old)
        os.replace(self.tmp, self.final)
        _remove(self._root)

    def discard(self) -> None:
        _remove(self._root)


def _remove(p: Path) -> None:
    if p.is_dir():
        shutil.rmtree(p)
    elif p.exists() or p.is_symlink():
        p.unlink()


class BagSink:
    """Replay's sink: the node's topics into an MCAP (or rosbag2 directory), tracks into YouTube-VIS results,
    overlay frames into a video; all under temporary names until :meth:`close` commits them.

    Every output of the node is written (replay "subscribes" to all), except the overlays without
    ``publish_overlay`` and ``camera_info`` without a recorded CameraInfo topic (``camera_info``)."""

    def __init__(self, output: Path, ytvis: Path, results: YtvisResults, factory: MessageFactory,
                 fmt: str = "mcap", overlay_video: Path | None = None, publish_overlay: bool = True,
                 node_name: str = "aerotrack", video_fps: float = 30.0, camera_info: bool = False) -> None:
        self.results = results
        self.topics = {k: (f"/{k}" if k == "diagnostics" else f"/{node_name}/{k}") for k in OUTPUTS}
        for key in (OVERLAYS if not publish_overlay else ()) + (("camera_info",) if not camera_info else ()):
            del self.topics[key]
        self._files = [AtomicPath(output), AtomicPath(ytvis)] + ([AtomicPath(overlay_video)] if overlay_video else [])
        self.writer = BagWriter(self._files[0].tmp, fmt=fmt, typestore=factory.store)
        for key, topic in self.topics.items():
            self.writer.add_topic(topic, OUTPUTS[key])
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
