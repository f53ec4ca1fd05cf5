"""Fixtures shared across test files (pytest loads this file before the tests of test/)."""

from __future__ import annotations

import fcntl
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
import underlay_build
from ros_domains import worker_count, worker_domains

UNDERLAY = pytest.StashKey[underlay_build.Build]()


def _is_xdist_worker(config: pytest.Config) -> bool:
    return hasattr(config, "workerinput")


def _xdist_controller(config: pytest.Config) -> bool:
    return not _is_xdist_worker(config) and bool(getattr(config.option, "numprocesses", None)) \
        and getattr(config.option, "dist", "no") != "no"


def _selects_colcon(config: pytest.Config) -> bool:
    """Whether the run's paths hold test_colcon.py with nothing that deselects by name (-k / -m):
    the xdist controller does not collect, so it decides from the command line."""
    if config.option.keyword or config.option.markexpr:
        return False
    colcon = (Path(__file__).parent / "test_colcon.py").resolve()
    args = [a.split("::")[0] for a in config.args] or [str(config.rootpath / "test")]
    return any(colcon == Path(a).resolve() or colcon.is_relative_to(Path(a).resolve()) for a in args)


@pytest.hookimpl(tryfirst=True)
def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist: the controller starts test_colcon's underlay build before the workers exist
    (they inherit its folder in ``underlay_build.ENV_VAR``); each worker gets its own ROS domains
    (test/ros_domains.py), a default ``ROS_DOMAIN_ID`` for processes started without one, and its share of
    the cores for torch. The controller (or the only process) compiles the geo kernels first."""
    if _xdist_controller(config) and _selects_colcon(config):
        build = config.stash[UNDERLAY] = underlay_build.start()
        os.environ[underlay_build.ENV_VAR] = str(build.root)
    if not _is_xdist_worker(config):
        # the compiled geo kernels (numba, cache=True) are compiled once here, before any worker or
        # subprocess could compile them at the same time (they then only load the cache)
        from aerotrack_ros.geo.stage import warm_kernels

        warm_kernels()
    if _is_xdist_worker(config):
        os.environ["ROS_DOMAIN_ID"] = str(worker_domains()[0])
        # a core per worker: torch's CPU ops would otherwise run a thread per core in every worker
        os.environ.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // worker_count())))


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list[pytest.Item]) -> None:
    """The files with tests that need test_colcon's ROS underlay and workspace (built from nothing: minutes)
    run last, so the background job has the whole session to finish (it shares the cores with the tests);
    without xdist the job starts here, as soon as a selected test needs it (test/underlay_build.py). The order
    is stable, so every xdist worker collects the same."""
    files = {item.path for item in items if "underlay" in getattr(item, "fixturenames", ())}
    if not files:
        return
    # whole files: xdist (--dist loadfile) schedules a file at once
    items[:] = [item for item in items if item.path not in files] + [item for item in items if item.path in files]
    if not _is_xdist_worker(config) and UNDERLAY not in config.stash:
        config.stash[UNDERLAY] = underlay_build.start()


def pytest_unconfigure(config: pytest.Config) -> None:
    build = config.stash.get(UNDERLAY, None)
    if build is not None:
        underlay_build.discard(build)


@pytest.fixture(scope="session")
def underlay(request: pytest.FixtureRequest) -> tuple[Path, float]:
    """A pip-wheel ROS 2 Jazzy underlay made from nothing, once per test session (started in the background
    by the xdist controller or at collection; built here when that did not happen, e.g. under -k)."""
    build = request.config.stash.get(UNDERLAY, None)
    if build is None and os.environ.get(underlay_build.ENV_VAR):
        build = underlay_build.attach(os.environ[underlay_build.ENV_VAR])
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
    and shared by every test of the session, xdist workers included (a file lock per checkpoint in the
    session's shared temporary folder): the back-end tests load it by path and never write to it
    (a test that needs to change one copies it first)."""
    import tiny_models as tm  # torch / transformers only once a test asks for a checkpoint

    base = tmp_path_factory.getbasetemp()
    root = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "tiny_checkpoints"
    root.mkdir(exist_ok=True)

    def get(name: str) -> Path:
        done = root / name
        with open(root / f"{name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # another worker may be building it
            if not done.is_dir():
                partial = root / f"{name}.partial"
                shutil.rmtree(partial, ignore_errors=True)
                builder, kwargs = _TINY[name]
                built = getattr(tm, builder)(partial, **kwargs)
                assert built == partial, f"{builder} wrote {built}, not {partial}"
                partial.rename(done)
        return done

    return get
