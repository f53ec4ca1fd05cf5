"""Write a generated clip as a bag (images, emulated detections, query) plus its YouTube-VIS GT."""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from ..bag import BagWriter, make_compressed_msg, make_detections_msg, make_image_msg, make_string_msg
from ..bag.names import COMPRESSED_TYPE, DETECTIONS_TYPE, IMAGE_TYPE, gt_beside
from .config import QUERY, ScenarioConfig
from .detections import DetectorConfig, DetectorEmulator
from .generator import SimFrame, generate
from .geo_export import GeoRecorder
from .gt import YtvisGT

log = logging.getLogger(__name__)
IMAGE_TOPIC = "/camera/image_raw"
COMPRESSED_TOPIC = "/camera/image_raw/compressed"
DETECTIONS_TOPIC = "/detections"
QUERY_TOPIC = "/aerotrack/query"


@dataclass(frozen=True)
class BagOptions:
    fmt: str = "mcap"  # mcap | rosbag2
    compressed: str | None = None  # None = raw rgb8 Image; "jpeg" | "png" = CompressedImage
    jpeg_quality: int = 85
    frame_id: str = "camera"
    query: str | None = QUERY  # None: no /aerotrack/query message
    detections: bool = True
    overwrite: bool = True


def write_scenario_bag(scenario: ScenarioConfig, out: str | Path, opts: BagOptions | None = None,
                       det: DetectorConfig | None = None) -> tuple[Path, Path]:
    """Generate ``scenario`` into the bag ``out`` and its GT beside it; returns (bag path, GT path)."""
    return write_frames_bag(generate(scenario), scenario, out, opts, det)


def write_frames_bag(frames: Iterable[SimFrame], scenario: ScenarioConfig, out: str | Path,
                     opts: BagOptions | None = None, det: DetectorConfig | None = None,
                     info: dict | None = None) -> tuple[Path, Path]:
    """Write rendered ``frames`` (of a clip described by ``scenario``: size, fps, name, seed) as the bag
    ``out`` with emulated detections, and its YouTube-VIS GT beside it (``info`` is merged into the GT's
    ``info``); returns (bag path, GT path)."""
    opts = opts or BagOptions()
    det_cfg = det or DetectorConfig(seed=scenario.seed)
    if opts.compressed not in (None, "jpeg", "png"):
        raise ValueError(f"compressed must be None, 'jpeg' or 'png', got {opts.compressed!r}")
    emulate = DetectorEmulator(det_cfg)
    gt = YtvisGT(scenario, Path(out).name.removesuffix(".mcap"), info)
    image_topic = COMPRESSED_TOPIC if opts.compressed else IMAGE_TOPIC
    with BagWriter(out, opts.fmt, overwrite=opts.overwrite) as w:
        ts = w.typestore
        geo = GeoRecorder(w, scenario, opts.frame_id) if scenario.geo is not None else None
        if geo is not None:
            gt.extra_info["geo"] = geo.info()
        if opts.query is not None:
            w.add_topic(QUERY_TOPIC, "std_msgs/msg/String")
        w.add_topic(image_topic, COMPRESSED_TYPE if opts.compressed else IMAGE_TYPE)
        if opts.detections:
            w.add_topic(DETECTIONS_TOPIC, DETECTIONS_TYPE)
        if opts.query is not None:
            w.write(QUERY_TOPIC, scenario.start_ns, make_string_msg(ts, opts.query))
        for f in frames:
            if geo is not None:  # the CameraInfo and poses before the image they belong to
                geo.frame(f)
            if opts.compressed:
                msg = make_compressed_msg(ts, f.image_rgb, f.stamp_ns, opts.frame_id, opts.compressed, opts.jpeg_quality)
            else:
                msg = make_image_msg(ts, f.image_rgb, f.stamp_ns, opts.frame_id)
            w.write(image_topic, f.stamp_ns, msg)
            if opts.detections:
                w.write(DETECTIONS_TOPIC, f.stamp_ns, make_detections_msg(ts, emulate(f), f.stamp_ns, opts.frame_id))
            gt.add(f, geo.ground_truth(f) if geo is not None else None)
    gpath = gt_beside(out)
    gt.write(gpath)
    log.info("wrote %s and %s (%d frames, %d tracks)", out, gpath, gt.n, len(gt.tracks))
    return Path(out), gpath
