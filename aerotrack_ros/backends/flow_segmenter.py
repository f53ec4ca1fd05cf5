"""Embedded CPU promptable video segmenter: box → mask on the keyframe, DIS optical flow propagation.

The keyframe turns each box prompt into a mask with a colour model or GrabCut on a padded ROI
(tiny boxes become the inscribed ellipse). Every later frame computes ONE dense DIS flow field
(current → previous, grayscale, optionally downscaled) and moves each object's mask with it:
small objects move rigidly by their median flow (so their shape never erodes), larger ones are
warped with ``cv2.remap`` on their ROI. An object ends when its mask vanishes or explodes or when it
leaves the image. When the colour under its mask no longer matches its keyframe colour (occluded by a
tree or a bridge, or gone) its mask is withheld: the object is hidden, coasts on its own recent motion
and is shown again where the colour under it and the template match are the object's again; it ends
after ``hide_frames`` hidden frames (``counts`` tallies hidden / shown again / ended hidden). The
published mask (``trim_bg``) leaves out the pixels whose colour the keyframe saw on the background
around the box and not on the object (an occluder over part of it, a template corner slipped onto the
road as the object turns); the tracked template stays whole. With ``camera_warp`` rigid masks also
follow the image's rotation and scale (a similarity fitted to the flow field). State is the previous
grayscale frame plus the current ROI masks only.

Files: flow_state.py (parameters, object state), flow_keyframe.py (box → mask), flow_propagation.py
(moving the masks), flow_kernels.py (batched numeric kernels); this module is the Segmenter itself.

Propagation is batched: the median flow, the appearance match's normalisation and peak search,
the motion update and the colour check run once per frame over all objects (flow_kernels.py),
with the same results as object by object. Masks are returned as :class:`CropMask` (tight crop +
origin, read-only arrays the segmenter never changes), so no full-frame array is made per object.
The segmenter may be driven from any one thread at a time (a lock serialises its methods).
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Sequence

import cv2
import numpy as np

from aerotrack_ros.backends.flow_keyframe import KeyframeMasks, _seed_grabcut
from aerotrack_ros.backends.flow_propagation import Propagation, camera_similarity
from aerotrack_ros.backends.flow_state import (
    _MASK_METHODS,
    _PRESETS,
    _REFINE,
    REMOVED_FIELDS,
    FlowSegmenterConfig,
    _ellipse,
    _largest_filled,
    _mask_iou,
    _Object,
    _tight,
    _with_pixels,
)
from aerotrack_ros.core.types import CropMask, Detection, check_box, check_image

log = logging.getLogger(__name__)
__all__ = ["FlowSegmenter", "FlowSegmenterConfig", "box_prompt_segmenter", "camera_similarity"]
# older private names, still importable from here (benchmarks/quality_prototypes.py uses some)
_REEXPORTED = (_MASK_METHODS, _PRESETS, _REFINE, _ellipse, _largest_filled, _mask_iou, _Object, _tight, _with_pixels,
               _seed_grabcut)


class FlowSegmenter(KeyframeMasks, Propagation):
    """Segmenter protocol on the CPU: keyframe colour/GrabCut masks, DIS-flow propagation."""

    Config = FlowSegmenterConfig  # the registry builds FlowSegmenter(Config(**segmenter.* params))
    removed_fields = REMOVED_FIELDS  # former segmenter.* fields: accepted with a WARN for one release (params)

    def __init__(self, config: FlowSegmenterConfig | None = None) -> None:
        self.config = config or FlowSegmenterConfig()
        self._dis = cv2.DISOpticalFlow_create(_PRESETS[self.config.flow_preset])
        self._lock = threading.Lock()  # one caller at a time, from whichever thread
        self._prev: np.ndarray | None = None  # previous grayscale frame (full size) ...
        self._prev_small: np.ndarray | None = None  # ... and the same frame at flow scale
        self._shape: tuple[int, int] | None = None
        self._objects: list[_Object] = []
        self._prior_map: np.ndarray | None = None  # cached match-map penalty (depends on search_px only)
        self._padded: np.ndarray | None = None  # keyframe gray with a 1 px replicated border (start only)
        self.timings: dict[str, float] = {}  # last frame: flow_ms, warp_ms (for benchmarks)
        # objects withheld (hidden: colour drift), shown again (re-anchored), ended while hidden
        self.counts: dict[str, int] = {"hidden": 0, "reappeared": 0, "ended_hidden": 0}

    # ------------------------------------------------------------------ protocol
    @property
    def state_frames(self) -> int:
        return 0 if self._prev is None else 1

    def reset(self) -> None:
        with self._lock:
            self._clear()

    def _clear(self) -> None:
        self._prev = None
        self._prev_small = None
        self._shape = None
        self._objects = []

    def start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict[int, CropMask]:
        with self._lock:
            return self._start(image, prompts)

    def track(self, image: np.ndarray) -> dict[int, CropMask]:
        with self._lock:
            return self._track(image)

    def _start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict[int, CropMask]:
        self._check_image(image, keyframe=True)
        self._clear()
        h, w = image.shape[:2]
        self._shape = (h, w)
        self._prev = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        self._prev_small = self._small(self._prev)
        self._padded = None
        scored: list[tuple[float, _Object]] = []
        for j, det in enumerate(prompts):
            try:
                box = check_box(det.box, (h, w), name=f"prompt {j} box")
                score = float(det.score)
            except (ValueError, TypeError, AttributeError) as exc:
                log.debug("skipping prompt %d: %s", j, exc)
                continue
            obj = self._init_object(image, j + 1, box)
            if obj is None:
                log.debug("skipping prompt %d: box %r gives no mask", j, box)
                continue
            scored.append((score, obj))
        self._padded = None
        self._objects = self._mask_nms(scored)
        return self._crop_masks()

    def _track(self, image: np.ndarray) -> dict[int, CropMask]:
        if self._prev is None:
            return {}
        self._check_image(image, keyframe=False)
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        small = self._small(gray)
        prev_small = self._prev_small
        self._prev, self._prev_small = gray, small
        if not self._objects:
            self.timings = {"flow_ms": 0.0, "warp_ms": 0.0}
            return {}
        t0 = cv2.getTickCount()
        flow = self._dis.calc(small, prev_small, None)  # current → previous (backward)
        if self.config.flow_scale < 1.0:
            h, w = self._shape
            flow = cv2.resize(flow, (w, h), interpolation=cv2.INTER_LINEAR) / self.config.flow_scale
        flow = np.ascontiguousarray(flow)
        t1 = cv2.getTickCount()
        if self.config.camera_warp:
            s, a = camera_similarity(flow)
            for o in self._objects:
                o.scale *= s
                o.angle += a
        self._objects = self._propagate(self._objects, flow, gray, image)
        t2 = cv2.getTickCount()
        f = 1000.0 / cv2.getTickFrequency()
        self.timings = {"flow_ms": (t1 - t0) * f, "warp_ms": (t2 - t1) * f}
        return self._crop_masks()

    # ------------------------------------------------------------------ helpers
    def _check_image(self, image: np.ndarray, keyframe: bool) -> None:
        check_image(image)
        if not keyframe and image.shape[:2] != self._shape:
            raise ValueError(f"image shape {image.shape[:2]} differs from the keyframe's {self._shape}")

    def _small(self, gray: np.ndarray) -> np.ndarray:
        s = self.config.flow_scale
        return gray if s >= 1.0 else cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)

    def _crop_masks(self) -> dict[int, CropMask]:
        """The live masks as CropMasks (already tight and inside the image: no scan, no copy)."""
        size = self._shape
        out: dict[int, CropMask] = {}
        for o in self._objects:
            if o.hidden:
                continue
            if o.shown is None:
                out[o.local_id] = CropMask(o.x0, o.y0, o.mask, size, o.area)  # type: ignore[arg-type]
            elif o.shown.area >= self.config.min_area_px:  # trimmed: nothing of the object's colour left → withheld
                out[o.local_id] = o.shown
        return out


def box_prompt_segmenter(
    config: FlowSegmenterConfig | None = None,
) -> Callable[[np.ndarray, Sequence], list[np.ndarray]]:
    """``segment(image_rgb, boxes) -> list[mask]`` for ``aerotrack-build-dataset --segmenter``.

    Masks come from the keyframe path (box → mask) prompted with the GT boxes; a box the
    segmenter rejects (degenerate, outside the image) gets its clipped rectangle.
    """
    seg = FlowSegmenter(config or FlowSegmenterConfig())

    def segment(image: np.ndarray, boxes: Sequence) -> list[np.ndarray]:
        masks = seg.start(image, [Detection(tuple(float(v) for v in b), "", 1.0) for b in boxes])
        seg.reset()
        h, w = image.shape[:2]
        out = []
        for j, b in enumerate(boxes):
            crop = masks.get(j + 1)
            if crop is not None:
                m = crop.full()
            else:
                m = np.zeros((h, w), bool)
                x1, y1 = max(0, math.floor(b[0])), max(0, math.floor(b[1]))
                m[y1 : max(y1, min(h, math.ceil(b[3]))), x1 : max(x1, min(w, math.ceil(b[2])))] = True
            out.append(m)
        return out

    return segment
