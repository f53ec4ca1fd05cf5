"""The paper's reported numbers (UAV-OVVIS / AeroTrack), for printing beside ours.

Source: the paper "UAV-OVVIS: Unmanned Aerial Vehicles Also Need Open-Vocabulary Video Instance
Segmentation" — Table 1 (AeroVIS comparison: per-category HOTA and GT-track-weighted overall mAP, DetA,
AssA, Mask J, HOTA), Table 2 (mAP on YouTube-VIS 2019 / 2021 and LV-VIS; LV-VIS of SAM3 is from its test
split) and Table 3 (LIA ablation, overall HOTA without / with LIA); also the README table image of the
released code, github.com/Dmygithub/AeroTrack. Values in percent as printed; None where the paper has "--".
"""

from __future__ import annotations

TABLE1_COLUMNS = ('person', 'car', 'truck', 'bus', 'bicycle', 'motorcycle', 'tricycle', 'boat', 'vehicle', 'mAP', 'DetA', 'AssA', 'MaskJ', 'HOTA')
# model -> column -> value
TABLE1: dict[str, dict[str, float]] = {
    'DEVA': {'person': 29.17, 'car': 52.9, 'truck': 23.88, 'bus': 30.12, 'bicycle': 16.31, 'motorcycle': 27.97, 'tricycle': 19.22, 'boat': 77.16, 'vehicle': 17.83, 'mAP': 10.99, 'DetA': 24.64, 'AssA': 53.74, 'MaskJ': 39.97, 'HOTA': 34.98},
    'GLEE': {'person': 17.14, 'car': 35.35, 'truck': 9.08, 'bus': 10.06, 'bicycle': 5.79, 'motorcycle': 9.89, 'tricycle': 9.54, 'boat': 17.28, 'vehicle': 31.14, 'mAP': 3.52, 'DetA': 16.75, 'AssA': 38.36, 'MaskJ': 47.12, 'HOTA': 24.71},
    'OV2Seg': {'person': 2.53, 'car': 15.2, 'truck': 0.0, 'bus': 8.23, 'bicycle': 0.0, 'motorcycle': 5.31, 'tricycle': 1.31, 'boat': 56.48, 'vehicle': 0.0, 'mAP': 0.4, 'DetA': 3.76, 'AssA': 27.26, 'MaskJ': 12.93, 'HOTA': 6.97},
    'CLIP-VIS': {'person': 3.03, 'car': 13.49, 'truck': 3.44, 'bus': 6.11, 'bicycle': 1.81, 'motorcycle': 3.0, 'tricycle': 4.14, 'boat': 12.72, 'vehicle': 18.54, 'mAP': 0.45, 'DetA': 4.95, 'AssA': 20.54, 'MaskJ': 16.24, 'HOTA': 9.55},
    'OVFormer': {'person': 2.44, 'car': 7.05, 'truck': 3.17, 'bus': 6.87, 'bicycle': 0.7, 'motorcycle': 2.4, 'tricycle': 1.97, 'boat': 31.16, 'vehicle': 12.44, 'mAP': 0.42, 'DetA': 1.57, 'AssA': 25.79, 'MaskJ': 8.18, 'HOTA': 5.94},
    'SAM3': {'person': 18.72, 'car': 19.03, 'truck': 43.04, 'bus': 65.97, 'bicycle': 25.57, 'motorcycle': 23.55, 'tricycle': 38.53, 'boat': 81.37, 'vehicle': 41.93, 'mAP': 5.43, 'DetA': 12.29, 'AssA': 56.83, 'MaskJ': 67.18, 'HOTA': 25.61},
    'YOLO-World + SAM2': {'person': 39.33, 'car': 59.51, 'truck': 20.78, 'bus': 35.15, 'bicycle': 23.28, 'motorcycle': 34.91, 'tricycle': 25.39, 'boat': 82.18, 'vehicle': 53.61, 'mAP': 22.05, 'DetA': 35.71, 'AssA': 64.97, 'MaskJ': 52.26, 'HOTA': 47.55},
    'Grounding DINO + SAM2': {'person': 38.92, 'car': 62.53, 'truck': 23.05, 'bus': 47.39, 'bicycle': 21.95, 'motorcycle': 34.19, 'tricycle': 25.75, 'boat': 84.02, 'vehicle': 52.89, 'mAP': 21.48, 'DetA': 37.13, 'AssA': 65.0, 'MaskJ': 54.74, 'HOTA': 48.42},
    'SAM3 + SAM3': {'person': 44.79, 'car': 63.35, 'truck': 50.44, 'bus': 67.58, 'bicycle': 30.21, 'motorcycle': 39.37, 'tricycle': 51.78, 'boat': 84.32, 'vehicle': 63.49, 'mAP': 22.19, 'DetA': 44.48, 'AssA': 67.61, 'MaskJ': 61.71, 'HOTA': 54.43},
    'YOLO-World + SAM3': {'person': 45.15, 'car': 66.34, 'truck': 47.72, 'bus': 66.6, 'bicycle': 28.83, 'motorcycle': 39.57, 'tricycle': 47.45, 'boat': 84.27, 'vehicle': 66.03, 'mAP': 23.1, 'DetA': 47.02, 'AssA': 67.08, 'MaskJ': 57.66, 'HOTA': 55.82},
    'Grounding DINO + SAM3': {'person': 45.17, 'car': 65.69, 'truck': 48.05, 'bus': 62.7, 'bicycle': 30.02, 'motorcycle': 37.13, 'tricycle': 48.17, 'boat': 83.73, 'vehicle': 65.73, 'mAP': 24.46, 'DetA': 46.44, 'AssA': 66.89, 'MaskJ': 58.65, 'HOTA': 55.39},
}
TABLE2_COLUMNS = ("YTVIS19", "YTVIS21", "LV-VIS")
TABLE2: dict[str, dict[str, float | None]] = {
    'DEVA': {'YTVIS19': 40.8, 'YTVIS21': None, 'LV-VIS': None},
    'OV2Seg': {'YTVIS19': 37.6, 'YTVIS21': 33.9, 'LV-VIS': 21.1},
    'GLEE': {'YTVIS19': 63.6, 'YTVIS21': None, 'LV-VIS': 30.3},
    'CLIP-VIS': {'YTVIS19': 42.3, 'YTVIS21': 39.5, 'LV-VIS': 32.1},
    'OVFormer': {'YTVIS19': 44.3, 'YTVIS21': 37.6, 'LV-VIS': 24.7},
    'BriVIS': {'YTVIS19': 45.3, 'YTVIS21': 39.5, 'LV-VIS': 27.7},
    'Troy-VIS': {'YTVIS19': None, 'YTVIS21': None, 'LV-VIS': 20.9},
    'OpenVIS': {'YTVIS19': None, 'YTVIS21': None, 'LV-VIS': 14.1},
    'SAM3': {'YTVIS19': None, 'YTVIS21': 57.4, 'LV-VIS': 36.3},
    'YOLO-World + SAM2': {'YTVIS19': 36.22, 'YTVIS21': 32.6, 'LV-VIS': 29.88},
    'Grounding DINO + SAM2': {'YTVIS19': 39.01, 'YTVIS21': 30.91, 'LV-VIS': 21.21},
    'SAM3 + SAM3': {'YTVIS19': 56.64, 'YTVIS21': 56.29, 'LV-VIS': 36.47},
    'YOLO-World + SAM3': {'YTVIS19': 47.7, 'YTVIS21': 49.31, 'LV-VIS': 35.63},
    'Grounding DINO + SAM3': {'YTVIS19': 47.74, 'YTVIS21': 48.11, 'LV-VIS': 34.97},
}
# model -> (overall HOTA w/o LIA, with LIA)
TABLE3: dict[str, tuple[float, float]] = {
    'YOLO-World + SAM2': (20.24, 47.55),
    'Grounding DINO + SAM2': (20.62, 48.42),
    'SAM3 + SAM3': (22.72, 54.43),
    'YOLO-World + SAM3': (23.29, 55.82),
    'Grounding DINO + SAM3': (23.22, 55.39),
}
# this project's back-end pairs (recognizer.backend + segmenter.backend) -> the paper's row
VARIANTS: dict[tuple[str, str], str] = {
    ("yolo_world", "sam2"): "YOLO-World + SAM2",
    ("grounding_dino", "sam2"): "Grounding DINO + SAM2",
    ("sam3", "sam3_video"): "SAM3 + SAM3",
    ("yolo_world", "sam3_video"): "YOLO-World + SAM3",
    ("grounding_dino", "sam3_video"): "Grounding DINO + SAM3",
}


def paper_row(recognizer: str, segmenter: str) -> tuple[str, dict[str, float]] | None:
    """The paper's Table 1 row of this back-end pair, or ``None`` (e.g. the CPU default has none)."""
    name = VARIANTS.get((recognizer, segmenter))
    return (name, TABLE1[name]) if name else None
