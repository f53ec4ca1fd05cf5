"""The released code's SAM3 settings applied to a loaded transformers model, and the offline cv-utils stand-in.

Shared by the SAM3 video Segmenter (``hf_sam3_video``) and the SAM3 tracker Segmenter (``hf_sam2``).
The released SAM3 variants set, after loading SAM3 (``sam3_tuning`` of their configs and the category
files): ``tracker.num_maskmem = 2``, ``tracker.max_obj_ptrs_in_encoder = 4``, ``max_trk_keep_alive = 4``,
and keep SAM3's hot-start (``hotstart_delay`` 15). transformers 5.x reads these as:

- ``Sam3TrackerVideoModel.num_maskmem`` (an attribute set from the config at load) for the mask memories,
  and ``config.max_object_pointers_in_encoder`` for the object pointers (read at every frame);
- the temporal encoding of the memories, ``memory_temporal_positional_encoding`` (one row per memory
  slot of the checkpoint, 7), is indexed by ``offset - 1``, the conditioning frame by ``-1`` (the last
  row). The released tracker indexes ``maskmem_tpos_enc[num_maskmem - t - 1]``: with ``num_maskmem`` 2 the
  previous frame takes row 0 and the conditioning frame row 1. Keeping the first ``num_maskmem`` rows
  gives transformers the same rows (row 0, and row ``num_maskmem - 1`` as the last one);
- ``Sam3VideoModel.max_trk_keep_alive`` / ``hotstart_delay`` (attributes set from the config at load).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)


def apply_tracker_memory(tracker: Any, num_maskmem: int, max_obj_ptrs: int, param: str = "segmenter.") -> None:
    """Set the tracker's mask memories and object pointers as the released ``sam3_tuning`` does.

    ``num_maskmem`` may not exceed the checkpoint's own (its temporal encoding has that many rows).
    """
    import torch

    have = int(tracker.config.num_maskmem)
    if not 1 <= int(num_maskmem) <= have:
        raise ValueError(f"{param}num_maskmem={num_maskmem}: the checkpoint has {have} mask memories; "
                         f"give 1..{have}")
    n = int(num_maskmem)
    tracker.num_maskmem = n
    tracker.config.num_maskmem = n
    enc = tracker.memory_temporal_positional_encoding
    if enc is not None and enc.shape[0] != n:
        tracker.memory_temporal_positional_encoding = torch.nn.Parameter(enc.detach()[:n].clone(),
                                                                         requires_grad=False)
    tracker.config.max_object_pointers_in_encoder = int(max_obj_ptrs)


def memory_settings(model: Any) -> dict[str, int]:
    """The memory, keep-alive and hot-start values a SAM3 video model runs with (for logs and tests)."""
    trk = model.tracker_model
    return {"num_maskmem": int(trk.num_maskmem),
            "max_obj_ptrs_in_encoder": int(trk.config.max_object_pointers_in_encoder),
            "memory_rows": int(getattr(trk.memory_temporal_positional_encoding, "shape", (0,))[0]),
            "max_trk_keep_alive": int(model.max_trk_keep_alive), "hotstart_delay": int(model.hotstart_delay),
            "hotstart_unmatch_thresh": int(model.hotstart_unmatch_thresh),
            "hotstart_dup_thresh": int(model.hotstart_dup_thresh)}


class _CvUtilsFallback:
    """Stand-in for the hub kernel ``kernels-community/cv-utils`` (unreachable offline).

    transformers' SAM3 video model uses it for the detector's mask-NMS (``generic_nms``) and for mask
    hole filling / sprinkle removal (``cc_2d``); without it both are silently skipped, so duplicate
    detections become duplicate objects. Written here because the kernel is only on the hub; the
    semantics follow transformers' calls: greedy NMS over a given IoU matrix, and 8-connected
    components with each pixel's component area.
    """

    @staticmethod
    def generic_nms(ious: Any, probs: Any, iou_threshold: float, use_iou_matrix: bool = True) -> Any:
        import torch

        order = torch.argsort(probs.float(), descending=True, stable=True).tolist()
        over = (ious > iou_threshold).cpu().numpy()
        suppressed = np.zeros(len(order), dtype=bool)
        keep = []
        for i in order:
            if suppressed[i]:
                continue
            keep.append(i)
            suppressed |= over[i]
        return torch.tensor(keep, dtype=torch.int64, device=probs.device)

    @staticmethod
    def cc_2d(mask: Any, get_counts: bool = True) -> tuple[Any, Any]:
        import cv2
        import torch

        arr = mask.to(torch.uint8).cpu().numpy()  # (N, 1, H, W)
        labels = np.zeros(arr.shape, dtype=np.int32)
        counts = np.zeros(arr.shape, dtype=np.int32)
        for n in range(arr.shape[0]):
            _, lab, stats, _ = cv2.connectedComponentsWithStats(arr[n, 0], connectivity=8)
            areas = stats[:, cv2.CC_STAT_AREA].astype(np.int32)
            areas[0] = 0  # cv2's label 0 is the zero pixels, which are not a component of the mask
            labels[n, 0] = lab
            counts[n, 0] = areas[lab]
        return (torch.from_numpy(labels).to(mask.device), torch.from_numpy(counts).to(mask.device))


def _install_cv_utils_fallback() -> None:
    from transformers.models.sam3_video import modeling_sam3_video as m

    m._load_cv_utils_kernel_once()
    if not m.cv_utils_kernel:
        m.cv_utils_kernel = _CvUtilsFallback()
        logger.info("SAM3 video: hub kernel cv-utils unavailable; using aerotrack's NMS / connected-components "
                    "stand-in")


def box_of(mask: np.ndarray) -> tuple[float, float, float, float]:
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if not len(rows):
        return (0.0, 0.0, 1.0, 1.0)
    return float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)
