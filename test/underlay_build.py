"""The ROS 2 underlay that test_colcon.py builds (scripts/ros_underlay.sh), started in the background.

The underlay is made from nothing once per session (a venv, pip installs, two interface builds: about
100 s, mostly one core). It is started as soon as the session knows a selected test needs it, so it runs
beside the tests that come first; test_colcon's ``underlay`` fixture then waits for it (:func:`wait`) and
fails with the script's output when it failed. Nothing about the build changes: same script, same clean
environment, a fresh directory.

Under pytest-xdist the controller starts it (conftest.py) and hands its folder to the workers in
``ENV_VAR``; a worker waits for the ``rc`` file the build writes when it ends, so one build serves every
worker and the controller, which outlives them, removes it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "ros_underlay.sh"
ENV_VAR = "AEROTRACK_TEST_UNDERLAY"  # the build folder, set by the xdist controller for its workers
# bash runs the script, then records its exit status where any process can read it
_RUN = 'bash "$1" "$2"; rc=$?; echo $rc > "$3.tmp" && mv "$3.tmp" "$3"; exit $rc'


def clean_env(**extra: str) -> dict[str, str]:
    """This process's environment minus its venv and any ROS/colcon settings (the underlay sets its own)."""
    drop = {"PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH",
            "LD_LIBRARY_PATH", "ROS_DISTRO", "ROS_VERSION", "ROS_PYTHON_VERSION", "ROS_DOMAIN_ID", ENV_VAR}
    env = {k: v for k, v in os.environ.items()
           if k not in drop and not k.startswith(("COLCON", "PYTEST_XDIST"))}
    venv_bin = str(Path(sys.prefix) / "bin")
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p and p != venv_bin)
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env


@dataclass
class Build:
    root: Path  # a temporary folder: the underlay is root/jazzy, the script's output root/build.log
    proc: subprocess.Popen | None  # None in an xdist worker: the controller owns the process
    t0: float = field(default_factory=time.monotonic)

    @property
    def path(self) -> Path:
        return self.root / "jazzy"

    @property
    def rc_file(self) -> Path:
        return self.root / "rc"


def start() -> Build:
    root = Path(tempfile.mkdtemp(prefix="aerotrack_underlay_"))
    log = open(root / "build.log", "w")  # noqa: SIM115 - closed by wait()/discard()
    proc = subprocess.Popen(["bash", "-c", _RUN, "underlay", str(SCRIPT), str(root / "jazzy"), str(root / "rc")],
                            cwd=ROOT, env=clean_env(), stdout=log, stderr=subprocess.STDOUT)
    log.close()  # the child holds its own descriptor
    return Build(root, proc)


def attach(root: str) -> Build:
    """The build another process (the xdist controller) started in ``root``."""
    return Build(Path(root), None)


def wait(build: Build, timeout: float = 1800) -> tuple[Path, float, str]:
    """(underlay path, seconds since this process began waiting or started it, script output);
    AssertionError when the script failed or did not end within ``timeout``."""
    deadline = time.monotonic() + timeout
    while not build.rc_file.exists():
        if build.proc is not None and build.proc.poll() is not None and not build.rc_file.exists():
            break  # killed before it could write its status
        if time.monotonic() > deadline:
            if build.proc is not None:
                build.proc.kill()
            raise AssertionError(f"{SCRIPT.name} still running after {timeout:.0f} s")
        time.sleep(0.5)
    text = build.rc_file.read_text().strip() if build.rc_file.exists() else ""
    rc = int(text) if text.lstrip("-").isdigit() else -1
    out = (build.root / "build.log").read_text(errors="replace")
    assert rc == 0, f"bash {SCRIPT} failed ({rc}):\n{out[-6000:]}"
    return build.path, time.monotonic() - build.t0, out


def discard(build: Build) -> None:
    if build.proc is None:
        return  # not ours
    if build.proc.poll() is None:
        build.proc.kill()
        build.proc.wait(30)
    shutil.rmtree(build.root, ignore_errors=True)
