"""Message ↔ numpy conversions (the cv_bridge replacement) and message builders for the writer.

Works on any object with the ROS field names: rosbags dataclasses, rclpy messages, mcap-ros2 objects.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Sequence

import cv2
import numpy as np
from rosbags.typesys.store import Typestore

from ..core.boxes import valid_rows
from ..core.errors import (
    CorruptImage,
    DeserializeError,
    EmptyData,
    ImageTooLarge,
    InvalidSize,
    SizeMismatch,
    UnsupportedEncoding,
)
from ..core.types import MAX_IMAGE_PIXELS, Detection, check_box
from .errors import BagError
from .names import COMPRESSED_TYPE, DETECTIONS_TYPE, IMAGE_TYPE, STRING_TYPE

log = logging.getLogger(__name__)

_CHANNELS = {"rgb8": 3, "bgr8": 3, "mono8": 1, "rgba8": 4, "bgra8": 4}


def stamp_to_ns(stamp: object) -> int:
    """builtin_interfaces/Time (``sec``, ``nanosec``) → int nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)  # type: ignore[attr-defined]


def _bytes_of(data: object) -> np.ndarray:
    if isinstance(data, np.ndarray):
        return data.reshape(-1).view(np.uint8) if data.dtype == np.uint8 else data.astype(np.uint8).reshape(-1)
    return np.frombuffer(bytes(data) if not isinstance(data, (bytes, bytearray, memoryview)) else data,
                         dtype=np.uint8)


def image_to_rgb(msg: object, max_pixels: int = MAX_IMAGE_PIXELS) -> np.ndarray:
    """sensor_msgs Image (rgb8, bgr8, mono8, rgba8, bgra8) or CompressedImage (jpeg, png) → RGB uint8 HxWx3.

    The declared size (Image width x height, or the JPEG/PNG header of a CompressedImage) is checked
    against ``max_pixels`` before anything is decoded, so a small file declaring a huge image costs
    nothing. Bad input raises an ``InputError`` subclass naming the cause.
    """
    if hasattr(msg, "format") and not hasattr(msg, "encoding"):
        return _compressed_to_rgb(msg, max_pixels)
    if not hasattr(msg, "encoding"):
        raise DeserializeError(f"not an image message: {type(msg).__name__}")
    enc = str(msg.encoding).lower()
    if enc not in _CHANNELS:
        raise UnsupportedEncoding(f"unsupported image encoding {msg.encoding!r} (supported: {', '.join(_CHANNELS)})")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    c = _CHANNELS[enc]
    if h <= 0 or w <= 0:
        raise InvalidSize(f"image has invalid size {w}x{h}")
    if h * w > max_pixels:
        raise ImageTooLarge(f"image {w}x{h} exceeds max_image_pixels={max_pixels}")
    if step < w * c:
        raise SizeMismatch(f"image step {step} is smaller than width*channels = {w * c} for {enc}")
    buf = _bytes_of(msg.data)
    if buf.size == 0:
        raise EmptyData(f"image data has 0 bytes, {enc} {w}x{h} needs {step * h}")
    if buf.size < step * (h - 1) + w * c:
        raise SizeMismatch(f"image data has {buf.size} bytes, {enc} {w}x{h} with step {step} needs {step * h}")
    if buf.size < step * h:  # last row without padding: pad view
        buf = np.concatenate([buf, np.zeros(step * h - buf.size, np.uint8)])
    arr = buf[: step * h].reshape(h, step)[:, : w * c].reshape(h, w, c)
    if enc == "rgb8":
        return np.ascontiguousarray(arr)
    if enc == "bgr8":
        return np.ascontiguousarray(arr[:, :, ::-1])
    if enc == "mono8":
        return cv2.cvtColor(arr[:, :, 0], cv2.COLOR_GRAY2RGB)
    if enc == "rgba8":
        return np.ascontiguousarray(arr[:, :, :3])
    return np.ascontiguousarray(arr[:, :, 2::-1])  # bgra8


_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers (baseline, progressive, lossless, arithmetic; not DHT C4, JPG C8, DAC CC)
_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def compressed_size(data: bytes | memoryview) -> tuple[int, int]:
    """(width, height) declared in a JPEG or PNG header, without decoding the image.

    Hand-written because OpenCV has no header-only read (IMREAD_REDUCED_* still allocates) and PIL is
    not a runtime dependency. ``CorruptImage`` when neither header is found.
    """
    w, h, _ = compressed_header(data)
    return w, h


# Huffman-coded JPEG spends at least 2 bits (a DC code, an end-of-block code) per 8x8 luma block in a
# sequential frame, at least 1 bit in a progressive one: data shorter than that cannot hold the declared size.
_MIN_BITS_PER_BLOCK = {0xC0: 2, 0xC1: 2, 0xC2: 1}


def check_jpeg_size(n_bytes: int, w: int, h: int, marker: int) -> None:
    """``CorruptImage`` when ``n_bytes`` of JPEG cannot encode a ``w`` x ``h`` frame (a header that lies)."""
    need = -(-w // 8) * -(-h // 8) * _MIN_BITS_PER_BLOCK.get(marker, 0) // 8
    if n_bytes < need:
        raise CorruptImage(f"JPEG header declares {w}x{h}, but {n_bytes} bytes cannot hold that image "
                           f"(at least {need} needed): the header lies")


def compressed_header(data: bytes | memoryview) -> tuple[int, int, int]:
    """(width, height, kind): kind is the JPEG start-of-frame marker (0xC0...), 0 for PNG."""
    b = bytes(data[:65536]) if len(data) > 65536 else bytes(data)
    if b.startswith(_PNG_MAGIC):
        if len(b) < 24 or b[12:16] != b"IHDR":
            raise CorruptImage("PNG data has no IHDR header")
        return int.from_bytes(b[16:20], "big"), int.from_bytes(b[20:24], "big"), 0
    if b[:2] == b"\xff\xd8":
        i = 2
        while i + 4 <= len(b):
            if b[i] != 0xFF:
                raise CorruptImage(f"JPEG data is corrupt (no marker at byte {i})")
            marker = b[i + 1]
            if marker == 0xFF:  # fill byte
                i += 1
                continue
            if marker in (0x01, *range(0xD0, 0xD8)):  # markers without a length
                i += 2
                continue
            length = int.from_bytes(b[i + 2 : i + 4], "big")
            if marker in _SOF and i + 9 <= len(b):
                return (int.from_bytes(b[i + 7 : i + 9], "big"), int.from_bytes(b[i + 5 : i + 7], "big"),
                        marker)
            if marker == 0xDA or length < 2:  # start of scan before any frame header
                break
            i += 2 + length
        raise CorruptImage("JPEG data has no frame header (SOF) in its first 64 KiB")
    raise CorruptImage("CompressedImage data is neither JPEG nor PNG")


def _compressed_to_rgb(msg: object, max_pixels: int = MAX_IMAGE_PIXELS) -> np.ndarray:
    fmt = str(msg.format).lower()  # type: ignore[attr-defined]
    if not any(k in fmt for k in ("jpeg", "jpg", "png")):
        raise UnsupportedEncoding(f"unsupported CompressedImage format {msg.format!r} (supported: jpeg, png)")  # type: ignore
    buf = _bytes_of(msg.data)  # type: ignore[attr-defined]
    if buf.size == 0:
        raise EmptyData(f"CompressedImage data has 0 bytes (format {msg.format!r})")  # type: ignore[attr-defined]
    try:
        w, h, kind = compressed_header(memoryview(buf))
    except CorruptImage as exc:
        raise CorruptImage(f"CompressedImage data ({buf.size} bytes, format {msg.format!r}) does not decode: "  # type: ignore
                           f"{exc}") from None
    if w <= 0 or h <= 0:
        raise InvalidSize(f"CompressedImage declares an invalid size {w}x{h}")
    if w * h > max_pixels:
        raise ImageTooLarge(f"CompressedImage declares {w}x{h}, which exceeds max_image_pixels={max_pixels}")
    if kind:
        check_jpeg_size(buf.size, w, h, kind)
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise CorruptImage(f"CompressedImage data ({buf.size} bytes, format {msg.format!r}) does not decode")  # type: ignore
    if img.dtype != np.uint8:
        img = (img >> 8).astype(np.uint8) if img.dtype == np.uint16 else img.astype(np.uint8)
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def detections_from_msg(msg: object) -> tuple[int, list[Detection]]:
    """vision_msgs Detection2DArray (or aerotrack_msgs DetectionArray) → (header stamp ns, detections).

    Detections with a degenerate or non-finite box are skipped (logged), not fatal.
    """
    header = getattr(msg, "header", None)
    dets = getattr(msg, "detections", None)
    if header is None or dets is None:
        raise BagError(f"not a detection array message (needs header and detections): {type(msg).__name__}")
    stamp = stamp_to_ns(header.stamp)
    out: list[Detection] = []
    for i, d in enumerate(dets):
        try:
            if hasattr(d, "bbox"):
                box, label, score = _from_detection2d(d)
            elif all(hasattr(d, k) for k in ("x1", "y1", "x2", "y2")):
                box = (float(d.x1), float(d.y1), float(d.x2), float(d.y2))
                label, score = str(getattr(d, "label", "")), float(getattr(d, "score", 1.0))
            else:
                raise BagError(f"detection {i} has neither bbox nor x1,y1,x2,y2")
        except ValueError as err:
            log.warning("stamp %d: skipping detection: %s", stamp, err)
            continue
        det = _checked(stamp, i, box, label, score)
        if det is not None:
            out.append(det)
    return stamp, out


def _checked(stamp: int, i: int, box: tuple, label: str, score: float) -> Detection | None:
    """Detection ``i`` of the message stamped ``stamp``, or None (logged) for a degenerate or non-finite
    box or score: the skip rule of both readers (:func:`detections_from_msg`, :func:`detections_from_cdr`)."""
    try:
        box = check_box(box, name=f"detection {i} box")
        if not math.isfinite(score):
            raise ValueError(f"detection {i} score is {score}")
    except ValueError as err:
        log.warning("stamp %d: skipping detection: %s", stamp, err)
        return None
    return Detection(box=box, label=label, score=score)


_U32, _STAMP, _F64, _BOX = struct.Struct("<I"), struct.Struct("<iI"), struct.Struct("<d"), struct.Struct("<5d")
_POSE_BYTES = (7 + 36) * 8  # ObjectHypothesisWithPose.pose: position, orientation, covariance (float64)


def detections_from_cdr(data: bytes | memoryview, msgtype: str, store: Typestore) -> tuple[int, list[Detection]]:
    """CDR bytes of a detections message → what :func:`detections_from_msg` returns for it (the same values,
    the same skipped detections and log lines).

    ``vision_msgs/msg/Detection2DArray`` (little-endian CDR) is read field by field with ``struct`` and its
    boxes checked in one numpy call, without building message objects (a dense scene has 130 detections a
    frame); any other type, or bytes that do not parse, go through the typestore.
    """
    if msgtype == DETECTIONS_TYPE and bytes(data[:2]) == b"\x00\x01":
        try:
            return _detection2d_array(memoryview(data))
        except (struct.error, UnicodeDecodeError, IndexError):
            pass  # malformed here: the typestore's deserialiser names the problem
    return detections_from_msg(store.deserialize_cdr(data, msgtype))


def _detection2d_array(buf: memoryview) -> tuple[int, list[Detection]]:
    pos = 4  # after the encapsulation header; alignment counts from there

    def align(n: int) -> None:
        nonlocal pos
        pos += -(pos - 4) % n

    def u32() -> int:
        nonlocal pos
        align(4)
        v = _U32.unpack_from(buf, pos)[0]
        pos += 4
        return v

    def string() -> str:
        nonlocal pos
        n = u32()
        s = bytes(buf[pos : pos + n - 1]).decode()
        if n < 1 or pos + n > len(buf):
            raise IndexError("string runs past the message")
        pos += n
        return s

    def header() -> int:
        nonlocal pos
        align(4)
        sec, nsec = _STAMP.unpack_from(buf, pos)
        pos += 8
        string()  # frame_id
        return sec * 1_000_000_000 + nsec

    stamp = header()
    rows, labels, scores = [], [], []
    for _ in range(u32()):
        header()
        label, score = "", 1.0
        for k in range(u32()):  # results: hypothesis (class_id, score) and pose
            cls = string()
            align(8)
            sc = _F64.unpack_from(buf, pos)[0]
            pos += 8 + _POSE_BYTES
            if k == 0:
                label, score = cls, sc
        align(8)
        cx, cy, _, w, h = _BOX.unpack_from(buf, pos)
        pos += 40
        string()  # id
        rows.append((cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2))
        labels.append(label)
        scores.append(score)
    if pos > len(buf):
        raise IndexError("message ends early")
    ok = valid_rows(np.asarray(rows, np.float64).reshape(-1, 4)) & np.isfinite(np.asarray(scores, np.float64))
    out: list[Detection] = []
    for i, (box, label, score, good) in enumerate(zip(rows, labels, scores, ok.tolist(), strict=True)):
        # the rows the vectorised check refused go through the one skip rule (its reason logged)
        det = Detection(box=box, label=label, score=score) if good else _checked(stamp, i, box, label, score)
        if det is not None:
            out.append(det)
    return stamp, out


def _from_detection2d(d: object) -> tuple[tuple[float, float, float, float], str, float]:
    center = d.bbox.center  # type: ignore[attr-defined]
    pos = getattr(center, "position", center)  # vision_msgs >= 4: center.position; 3.x: center.x
    cx, cy = float(pos.x), float(pos.y)
    w, h = float(d.bbox.size_x), float(d.bbox.size_y)  # type: ignore[attr-defined]
    label, score = "", 1.0
    if len(d.results):  # type: ignore[attr-defined]
        r = d.results[0]  # type: ignore[attr-defined]
        hyp = getattr(r, "hypothesis", r)  # 4.x: results[0].hypothesis; 3.x: results[0].id/.score
        label = str(getattr(hyp, "class_id", getattr(hyp, "id", "")))
        score = float(hyp.score)
    return (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), label, score


# -- builders (rosbags typestore dataclasses) -------------------------------------------------------
def _header(ts: Typestore, stamp_ns: int, frame_id: str) -> object:
    t = ts.types
    return t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=int(stamp_ns // 1_000_000_000),
                                               nanosec=int(stamp_ns % 1_000_000_000)),
        frame_id=frame_id)


def make_image_msg(ts: Typestore, image_rgb: np.ndarray, stamp_ns: int, frame_id: str = "camera") -> object:
    """RGB uint8 HxWx3 → sensor_msgs/msg/Image (rgb8)."""
    if image_rgb.dtype != np.uint8 or image_rgb.ndim != 3 or image_rgb.shape[2] != 3:
        raise ValueError(f"image must be uint8 HxWx3, got {image_rgb.dtype} {image_rgb.shape}")
    h, w, _ = image_rgb.shape
    return ts.types[IMAGE_TYPE](header=_header(ts, stamp_ns, frame_id), height=h, width=w, encoding="rgb8",
                                is_bigendian=0, step=3 * w,
                                data=np.ascontiguousarray(image_rgb).reshape(-1))


def make_compressed_msg(ts: Typestore, image_rgb: np.ndarray, stamp_ns: int, frame_id: str = "camera",
                        fmt: str = "jpeg", quality: int = 85) -> object:
    """RGB uint8 HxWx3 → sensor_msgs/msg/CompressedImage (``fmt`` jpeg or png)."""
    if fmt not in ("jpeg", "png"):
        raise ValueError(f"compressed format must be jpeg or png, got {fmt!r}")
    bgr = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR)
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if fmt == "jpeg" else [cv2.IMWRITE_PNG_COMPRESSION, 6]
    ok, enc = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", bgr, params)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {image_rgb.shape} image as {fmt}")
    return ts.types[COMPRESSED_TYPE](header=_header(ts, stamp_ns, frame_id), format=fmt, data=enc.reshape(-1))


def make_detections_msg(ts: Typestore, detections: Sequence[Detection], stamp_ns: int,
                        frame_id: str = "camera", ids: Sequence[str] | None = None) -> object:
    """Detections (x1, y1, x2, y2, label, score) → vision_msgs/msg/Detection2DArray: ``results[0].hypothesis`` =
    (label, score), ``bbox`` = the box (centre, size), pose unset; ``Detection2D.id`` = ``ids[i]`` ('' without)."""
    t = ts.types
    hdr = _header(ts, stamp_ns, frame_id)
    out = []
    for i, d in enumerate(detections):
        x1, y1, x2, y2 = (float(v) for v in d.box)
        pose = t["geometry_msgs/msg/PoseWithCovariance"](
            pose=t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=np.zeros(36, dtype=np.float64))
        hyp = t["vision_msgs/msg/ObjectHypothesisWithPose"](
            hypothesis=t["vision_msgs/msg/ObjectHypothesis"](class_id=d.label, score=float(d.score)), pose=pose)
        bbox = t["vision_msgs/msg/BoundingBox2D"](
            center=t["vision_msgs/msg/Pose2D"](
                position=t["vision_msgs/msg/Point2D"](x=(x1 + x2) / 2, y=(y1 + y2) / 2), theta=0.0),
            size_x=x2 - x1, size_y=y2 - y1)
        out.append(t["vision_msgs/msg/Detection2D"](header=hdr, results=[hyp], bbox=bbox,
                                                     id=ids[i] if ids is not None else ""))
    return t[DETECTIONS_TYPE](header=hdr, detections=out)


def make_string_msg(ts: Typestore, text: str) -> object:
    """std_msgs/msg/String."""
    return ts.types[STRING_TYPE](data=text)
