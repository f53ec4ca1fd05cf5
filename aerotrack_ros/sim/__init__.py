"""Synthetic UAV scenes with exact instance ground truth (numpy + OpenCV), and bags made from them."""

from .config import CATEGORIES, QUERY, ScenarioConfig, scenario_presets
from .generator import SimFrame, SimObject, generate

__all__ = ["CATEGORIES", "QUERY", "ScenarioConfig", "SimFrame", "SimObject", "generate", "scenario_presets"]
