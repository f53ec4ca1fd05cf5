"""One frame's tracks → geo tracks: contact points, ground projection, WGS84, velocity, covariance.

Used by the frame path (``aerotrack_ros/geo_frames.py``) of the node and of replay. A frame gets no geo
output — counted under its cause, never guessed — when its pose is stale or missing, the camera is
uncalibrated, or the height above ground is not positive.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import chain
from operator import attrgetter

import numpy as np

from .camera import CameraModel
from .config import GeoConfig
from .poses import GeoPose, PoseInputs, PoseUnavailable
from .projection import ground_points
from .rotations import R_BODY_OPTICAL
from .velocity import VelocityTracker
from .wgs84 import LocalFrame

log = logging.getLogger("aerotrack_ros.geo")


@dataclass
class GeoTrack:
    """One visible track on the ground: WGS84 position, ENU covariance (3x3, m²), ENU velocity (m/s)."""

    global_id: int
    label: str
    score: float
    lat: float
    lon: float
    alt: float
    covariance: np.ndarray
    velocity: tuple[float, float]
    velocity_valid: bool
    pixel: tuple[float, float]
    range_m: float


@dataclass
class GeoFrame:
    """One frame's geo tracks as arrays (N = tracks): ids, labels, scores, lat, lon, alt, covariance
    N x 3 x 3 (ENU m²), velocity N x 2 (ENU m/s, NaN where not valid), velocity_valid, pixel N x 2, range_m."""

    stamp: int
    frame_id: str
    frame_index: int
    pose: GeoPose
    ids: list[int] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)
    scores: list[float] = field(default_factory=list)
    lat: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lon: np.ndarray = field(default_factory=lambda: np.zeros(0))
    alt: np.ndarray = field(default_factory=lambda: np.zeros(0))
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    velocity_valid: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    pixel: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    range_m: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def tracks(self) -> list[GeoTrack]:
        """The same, one object per track (convenience; the outputs read the arrays)."""
        return [GeoTrack(self.ids[k], self.labels[k], self.scores[k], float(self.lat[k]), float(self.lon[k]),
                         float(self.alt[k]), self.covariance[k], (float(self.velocity[k, 0]), float(self.velocity[k, 1])),
                         bool(self.velocity_valid[k]), (float(self.pixel[k, 0]), float(self.pixel[k, 1])),
                         float(self.range_m[k])) for k in range(len(self.ids))]


_MASK_FIELDS = attrgetter("crop", "x0", "y0", "area")
_SHAPE = attrgetter("shape")


def centroids(masks: Sequence[object]) -> tuple[list[int], np.ndarray]:
    """(indices of the masks that have pixels, N x 2 mask centroids); pixel centres at integer coordinates,
    as OpenCV and CameraInfo's K. Every crop's pixels in one array, summed per mask by one compiled loop
    (``kernels.mask_centroids``); the per-mask Python work is C-level ``map`` calls (a frame's masks are
    many and small: Python's per-item cost is what counts)."""
    from . import kernels  # numba: imported with the first geo frame, not at start-up

    if not masks:
        return [], np.zeros((0, 2))
    crops, x0, y0, area = zip(*map(_MASK_FIELDS, masks))
    if all(area):
        idx = list(range(len(masks)))
    else:
        idx = [i for i, a in enumerate(area) if a]
        if not idx:
            return idx, np.zeros((0, 2))
        crops, x0, y0 = (tuple(v[i] for i in idx) for v in (crops, x0, y0))
    out = np.empty((len(crops), 2))
    shapes = np.fromiter(chain.from_iterable(map(_SHAPE, crops)), dtype=np.int64, count=2 * len(crops))
    try:  # every crop's bytes one after the other: one C-level join of contiguous crops
        flat = np.frombuffer(b"".join(crops), dtype=np.uint8)
    except (ValueError, BufferError, TypeError):  # a crop that is a strided view
        flat = np.concatenate(list(map(np.ndarray.ravel, crops))).view(np.uint8)
    kernels.mask_centroids(flat, shapes.reshape(-1, 2), out)
    out += np.fromiter(x0 + y0, dtype=np.float64, count=2 * len(crops)).reshape(2, -1).T
    return idx, out


def contact_points(instances: Sequence[object], contact: str = "centroid") -> tuple[list[int], np.ndarray]:
    """(indices of the instances with a mask, N x 2 contact pixels): the mask centroid (:func:`centroids`),
    or the box's bottom-centre; pixel centres at integer coordinates, as OpenCV and CameraInfo's K."""
    if contact != "bottom_centre":
        return centroids([inst.mask for inst in instances])  # type: ignore[attr-defined]
    idx = [i for i, inst in enumerate(instances) if inst.mask.area]  # type: ignore[attr-defined]
    if not idx:
        return idx, np.zeros((0, 2))
    b = np.array([instances[i].box for i in idx], dtype=np.float64)  # type: ignore[attr-defined]
    return idx, np.column_stack([(b[:, 0] + b[:, 2] - 1) / 2, b[:, 3] - 0.5])


_WARM: list[bool] = [False]


def warm_kernels() -> None:
    """Load (or, the first time on a machine, compile: ~4 s) the compiled geo kernels by running a tiny frame
    through each, with every argument layout the stage and the outputs use, so that a stream's first frame
    does not wait for them (a GeoStage calls this when it is made: a node's configure, replay's start)."""
    if _WARM[0]:
        return
    _WARM[0] = True
    from aerotrack_ros.core.types import CropMask, FrameResult, Instance
    from aerotrack_ros.geo_encode import geo_tracks_cdr
    from aerotrack_ros.geo_frames import geojson_message

    from .projection import project_to_ground
    from .rotations import matrix_quat, rpy_matrix

    st = GeoStage(GeoConfig(fix_topic="f", attitude_topic="a", mount_rpy_deg=(0.0, 60.0, 0.0), ground_altitude=0.0))
    for t in (0, 100_000_000, 300_000_000):
        st.inputs.fix.add(t, [47.0, 8.0, 100.0, 1.0, 0.0, 1.0])
        st.inputs.attitude.add(t, matrix_quat(rpy_matrix(0.0, 0.0, 0.3)))
    info = type("Info", (), {"k": [500.0, 0, 320, 0, 500.0, 256, 0, 0, 1], "d": [-0.1, 0.01, 0, 0, 0],
                             "distortion_model": "plumb_bob", "width": 640, "height": 512})()
    m = CropMask.from_crop(np.ones((4, 6), bool), 300, 300, (512, 640))
    for t in (0, 300_000_000):
        g = st.compute(FrameResult(0, t, "c", (512, 640), True, 0, [Instance(1, 1, "car", 0.5, m, m.box)]), info)
        if g is not None:
            geo_tracks_cdr(g)
            geojson_message(g)
    project_to_ground(st.camera(info, (512, 640)), [[320.0, 300.0]], np.eye(3), 100.0, 1.0, 0.01, 1.0)
    st.camera(info, (512, 640)).pixel_derivative(np.zeros((1, 2)))


class GeoStage:
    """The geo state of one stream: its pose inputs, the track histories (velocity), the counts."""

    def __init__(self, config: GeoConfig) -> None:
        warm_kernels()
        self.config = config
        self.inputs = PoseInputs(config.mount, config.ground_altitude, config.pose_tolerance_s,
                                 use_gimbal=bool(config.gimbal_topic), use_range=bool(config.range_topic))
        self.velocity = VelocityTracker(config.velocity_window_s)
        self.counts: Counter = Counter()
        self._ref: LocalFrame | None = None  # the stream's fixed ENU frame (velocities)
        self._camera: tuple[int, tuple[int, int], CameraModel] | None = None
        self._lock = threading.Lock()

    def camera(self, camera_info: object | None, image_size: tuple[int, int]) -> CameraModel:
        if camera_info is None:
            raise ValueError("no CameraInfo received (camera_info_topic)")
        cached = self._camera
        if cached is None or cached[0] != id(camera_info) or cached[1] != tuple(image_size):
            model = CameraModel.from_camera_info(camera_info, image_size)
            self._camera = cached = (id(camera_info), tuple(image_size), model)  # type: ignore[assignment]
        return cached[2]  # type: ignore[index]

    def pose_at(self, stamp_ns: int) -> GeoPose | PoseUnavailable:
        try:
            return self.inputs.pose_at(stamp_ns)
        except PoseUnavailable as exc:
            return exc

    def count(self, key: str, n: int = 1) -> None:
        with self._lock:
            self.counts[key] += n

    def compute(self, result: object, camera_info: object | None, pose: GeoPose | PoseUnavailable | None = None
                ) -> GeoFrame | None:
        """The geo tracks of ``result`` (a FrameResult); ``pose`` resolved already (replay) or looked up now."""
        r = result
        if pose is None:
            pose = self.pose_at(r.stamp)  # type: ignore[attr-defined]
        if isinstance(pose, PoseUnavailable):
            self.count(f"skipped.{pose.cause}")
            return None
        try:
            cam = self.camera(camera_info, r.image_size)  # type: ignore[attr-defined]
        except ValueError:
            self.count("skipped.no_camera_info")
            return None
        cfg = self.config
        insts = r.instances  # type: ignore[attr-defined]
        idx, px = contact_points(insts, cfg.contact)
        ground = LocalFrame(pose.lat, pose.lon, pose.ground_alt)
        if self._ref is None:
            self._ref = ground
        n_px = len(px)
        cov = np.zeros((n_px, 3, 3))  # east/north block from the projection, the height's variance below
        en, valid, rng, all_valid = ground_points(cam, px, pose.r_enu_camera @ R_BODY_OPTICAL, pose.height,
                                                  cfg.pixel_sigma_px, math.radians(cfg.attitude_sigma_deg),
                                                  cfg.height_sigma_m, cov[:, :2, :2])
        if pose.fix_cov is not None:
            cov[:, :2, :2] += pose.fix_cov
        cov[:, 2, 2] = cfg.height_sigma_m ** 2
        n_ok = n_px if all_valid else int(np.count_nonzero(valid))
        if n_ok < n_px:
            ok = np.flatnonzero(valid)
            self.count("tracks_above_horizon", n_px - n_ok)
            chosen = [insts[idx[j]] for j in ok]
            en, cov, px, rng = en[:, ok], cov[ok], px[ok], rng[ok]
        else:  # all of them (the usual case): no copies
            chosen = insts if n_px == len(insts) else [insts[i] for i in idx]
        lat, lon, alt = ground.to_geodetic(en)
        de, dn, _ = self._ref.to_enu(pose.lat, pose.lon, pose.ground_alt)
        ids = [int(i.global_id) for i in chosen]
        np.add(en[0], de, out=en[0])  # the stream's fixed frame (in place: after the WGS84 conversion)
        np.add(en[1], dn, out=en[1])
        vel, vel_ok = self.velocity.update(r.stamp / 1e9, ids, en)  # type: ignore[attr-defined]
        out = GeoFrame(r.stamp, r.frame_id, r.frame_index, pose, ids,  # type: ignore[attr-defined]
                       [str(i.label) for i in chosen], [float(i.score) for i in chosen], lat, lon, alt, cov, vel,
                       vel_ok, px, rng)
        with self._lock:
            self.counts["frames"] += 1
            self.counts["tracks"] += n_ok
        return out

    def compute_safe(self, result: object, camera_info: object | None, frame: object) -> GeoFrame | None:
        """:meth:`compute` for the frame path: the pose the frame carries (replay) or the live one; a failure
        costs that frame's geo output only (logged, counted), never the frame."""
        try:
            return self.compute(result, camera_info, getattr(frame, "geo_pose", None))
        except Exception:
            log.exception("frame %s: geo output failed", getattr(frame, "index", "?"))
            self.count("skipped.internal_error")
            return None

    def reset_stream(self) -> None:
        self.velocity.reset()
        self._ref = None

    def values(self) -> dict[str, object]:
        """Diagnostics: ``geo.frames`` (frames with geo output), ``geo.tracks``, ``geo.skipped.<cause>``."""
        with self._lock:
            return {f"geo.{k}": v for k, v in sorted(self.counts.items())}
