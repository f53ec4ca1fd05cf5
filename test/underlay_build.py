"""The ROS 2 underlay that test_colcon.py builds (scripts/ros_underlay.sh), started in the background.

The underlay is made from nothing once per session (a venv, pip installs, two interface builds: about
100 s, mostly one core). conftest.py starts it as soon as collection shows a selected test needs it,
so it runs beside the tests that come first; test_colcon's ``underlay`` fixture then waits for it
(:func:`wait`) and fails with the script's output when it failed. Nothing about the build changes:
same script, same clean environment, a fresh directory.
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


def clean_env(**extra: str) -> dict[str, str]:
    """This process's environment minus its venv and any ROS/colcon settings (the underlay sets its own)."""
    drop = {"PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH",
            "LD_LIBRARY_PATH", "ROS_DISTRO", "ROS_VERSION", "ROS_PYTHON_VERSION", "ROS_DOMAIN_ID"}
    env = {k: v for k, v in os.environ.items() if k not in drop and not k.startswith("COLCON")}
    venv_bin = str(Path(sys.prefix) / "bin")
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p and p != venv_bin)
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env


@dataclass
class Build:
    root: Path  # a temporary folder: the underlay is root/jazzy, the script's output root/build.log
    proc: subprocess.Popen
    t0: float = field(default_factory=time.monotonic)

    @property
    def path(self) -> Path:
        return self.root / "jazzy"


def start() -> Build:
    root = Path(tempfile.mkdtemp(prefix="aerotrack_underlay_"))
    log = open(root / "build.log", "w")  # noqa: SIM115 - closed by wait()/discard()
    proc = subprocess.Popen(["bash", str(SCRIPT), str(root / "jazzy")], cwd=ROOT, env=clean_env(),
                            stdout=log, stderr=subprocess.STDOUT)
    log.close()  # the child holds its own descriptor
    return Build(root, proc)


def wait(build: Build, timeout: float = 1800) -> tuple[Path, float, str]:
    """(underlay path, seconds since the start, script output); AssertionError when the script failed."""
    try:
        rc = build.proc.wait(timeout)
    except subprocess.TimeoutExpired:
        build.proc.kill()
        raise AssertionError(f"{SCRIPT.name} still running after {timeout:.0f} s") from None
    out = (build.root / "build.log").read_text(errors="replace")
    assert rc == 0, f"bash {SCRIPT} failed ({rc}):\n{out[-6000:]}"
    return build.path, time.monotonic() - build.t0, out


def discard(build: Build) -> None:
    if build.proc.poll() is None:
        build.proc.kill()
        build.proc.wait(30)
    shutil.rmtree(build.root, ignore_errors=True)
