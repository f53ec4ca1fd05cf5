"""Fixtures shared across test files (pytest loads this file before the tests of test/)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
import underlay_build

UNDERLAY = pytest.StashKey[underlay_build.Build]()


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list[pytest.Item]) -> None:
    """Start test_colcon's ROS underlay build (minutes, from nothing) in the background as soon as a selected
    test needs it, so it overlaps the tests that run before test_colcon (test/underlay_build.py)."""
    if any("underlay" in getattr(item, "fixturenames", ()) for item in items):
        config.stash[UNDERLAY] = underlay_build.start()


def pytest_unconfigure(config: pytest.Config) -> None:
    build = config.stash.get(UNDERLAY, None)
    if build is not None:
        underlay_build.discard(build)


@pytest.fixture(scope="session")
def underlay(request: pytest.FixtureRequest) -> tuple[Path, float]:
    """A pip-wheel ROS 2 Jazzy underlay made from nothing, once per test session (started in the background
    at collection; built here when that did not happen, e.g. the fixture requested dynamically)."""
    build = request.config.stash.get(UNDERLAY, None)
    if build is None:
        build = request.config.stash[UNDERLAY] = underlay_build.start()
    path, secs, _ = underlay_build.wait(build)
    return path, secs

# test/tiny_models.py's builder and its arguments by checkpoint name (each seeded: the same checkpoint
# whoever builds it). The SAM3 video checkpoint at 112 px input (a multiple of 28, as the builder needs)
# rather than the builder's 224: the tests check the back-ends' plumbing, not mask quality, and this model
# runs a detector and a tracker per object on every frame (a quarter of the image tokens at 112).
_TINY: dict[str, tuple[str, dict]] = {
    "gdino": ("build_grounding_dino", {}), "owl": ("build_owlv2", {}), "sam2": ("build_sam2_video", {}),
    "sam3": ("build_sam3", {}), "sam3t": ("build_sam3_tracker_video", {}),
    "sam3v": ("build_sam3_video", {"image_size": 112})}


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Path]:
    """``tiny_checkpoint(name)`` → the directory of that tiny random model (``_TINY``), built on first use
    and shared by every test of the session: the back-end tests load it by path and never write to it
    (a test that needs to change one copies it first)."""
    import tiny_models as tm  # torch / transformers only once a test asks for a checkpoint

    root = tmp_path_factory.mktemp("tiny_checkpoints")
    built: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in built:
            builder, kwargs = _TINY[name]
            built[name] = getattr(tm, builder)(root / name, **kwargs)
        return built[name]

    return get
