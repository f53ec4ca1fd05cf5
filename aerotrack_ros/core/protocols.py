"""The two model roles of the paper's figure: (a) Recognizer and (b) Segmenter.

Backends implement these; the engine only talks to them through these methods.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from aerotrack_ros.core.types import Detection


@runtime_checkable
class Recognizer(Protocol):
    """Text-conditioned open-vocabulary detector run on keyframes.

    ``detect`` returns raw candidates (any order, any count); the engine applies the paper's
    post-processing (confidence filter → NMS → max detections → budget N) afterwards.
    ``stamp`` (ns) lets recognizers that consume an external detector look up their input.
    """

    def detect(self, image: np.ndarray, phrases: Sequence[str], stamp: int) -> list[Detection]: ...


@runtime_checkable
class Segmenter(Protocol):
    """Promptable video segmenter that only ever holds state for the current segment.

    ``start`` resets any previous state, segments ``prompts`` on the keyframe and returns
    ``{local_id: mask}`` where local id ``j + 1`` belongs to ``prompts[j]`` (prompts it rejects,
    e.g. by mask-NMS, are simply absent). ``track`` propagates causally to the next frame and
    returns a mask per still-live local id. A mask is a ``CropMask`` (tight crop + origin: the form
    every encoder uses) or a full-frame H x W bool array. Objects the segmenter finds itself get ids
    above ``len(prompts)`` and are described (label, score) in an optional ``extra_prompts`` mapping.
    ``reset`` frees all segment state. Optional attributes the engine reads: ``prompts_up_to_max_detections``
    (true: hand it the boxes up to ``max_detections``, not the first ``budget``) and ``prompted_once_with``
    (the phrases of a session prompted once per stream: while the query is these, no new segment starts).
    ``state_frames`` reports how many frames of history the segmenter currently holds.
    """

    def start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict[int, np.ndarray]: ...

    def track(self, image: np.ndarray) -> dict[int, np.ndarray]: ...

    def reset(self) -> None: ...

    @property
    def state_frames(self) -> int: ...
