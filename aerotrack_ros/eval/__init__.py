"""AeroVIS evaluation (no rclpy/torch): HOTA family, YouTube-VIS mAP, Mask J, IDF1 on YouTube-VIS JSON.

``evaluate(gt, results)`` validates a GT dict and a results list and returns
``{"per_category": {NAME: {...}}, "overall": {...}}`` with values in percent.
"""

from __future__ import annotations

from aerotrack_ros.eval.io import EvalData, load, load_json, parse_gt, parse_results
from aerotrack_ros.eval.metrics import compute

__all__ = ["EvalData", "compute", "evaluate", "evaluate_files", "load", "load_json", "parse_gt", "parse_results"]


def evaluate(gt: dict, results: list) -> dict:
    """Validate YouTube-VIS GT (dict) and results (list) and compute all metrics (percent)."""
    return compute(parse_results(results, parse_gt(gt)))


def evaluate_files(gt_path: str, results_path: str) -> dict:
    """Same as :func:`evaluate` from JSON files (errors name the file)."""
    return compute(load(gt_path, results_path))
