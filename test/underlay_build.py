"""The ROS 2 underlay and colcon workspace that test_colcon.py uses, built in the background.

Once per session, from nothing: the underlay (scripts/ros_underlay.sh: a venv, pip installs, two interface
builds: about 100 s, mostly one core), then the workspace: ``ws/src/aerotrack_ros`` = a clean clone of this
repository's HEAD, ``colcon list`` and a plain ``colcon build`` with the underlay sourced (about 60 s). The job
is started as soon as the session knows a selected test needs it, so it runs beside the tests that come first
(they leave a third of the two cores idle: ROS tests mostly wait); test_colcon's fixtures then wait for it
(:func:`wait`) and fail with its output when a step failed. Nothing about either build changes: same script,
same commands, same clean environment, fresh directories.

Under pytest-xdist the controller starts it (conftest.py) and hands its folder to the workers in
``ENV_VAR``; a worker waits for the ``rc`` file the job writes when it ends, so one build serves every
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
# bash runs the underlay script, then builds the workspace, and records the exit status where any process can
# read it (the step that failed is the log's last "[job]" line)
_RUN = r"""
ul="$1" ws="$2" rc_file="$3" repo="$4"
finish() { echo "$1" > "$rc_file.tmp" && mv "$rc_file.tmp" "$rc_file"; exit "$1"; }
echo "[job] bash $0 $ul"
bash "$0" "$ul" || finish $?
echo "[job] workspace $ws"
mkdir -p "$ws/src" && git clone --quiet "$repo" "$ws/src/aerotrack_ros" || finish $?
cd "$ws" || finish $?
(source "$ul/setup.bash" && colcon list) > "$ws/colcon_list.txt" 2>&1 || { cat "$ws/colcon_list.txt"; finish 3; }
t0=$(date +%s.%N)
(source "$ul/setup.bash" && colcon build) > "$ws/colcon_build.log" 2>&1
rc=$?
echo "$t0 $(date +%s.%N)" > "$ws/colcon_build.time"
[ $rc -eq 0 ] || { tail -c 6000 "$ws/colcon_build.log"; echo "[job] colcon build failed"; }
finish $rc
"""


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
    root: Path  # a temporary folder: the underlay root/jazzy, the workspace root/ws, the job's output root/build.log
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
    underlay = root / "jazzy"
    args = [str(SCRIPT), str(underlay), str(workspace_of(underlay)), str(root / "rc"), str(ROOT)]
    proc = subprocess.Popen(["bash", "-c", _RUN, *args], cwd=ROOT, env=clean_env(), stdout=log,
                            stderr=subprocess.STDOUT)
    log.close()  # the child holds its own descriptor
    return Build(root, proc)


def workspace_of(underlay: Path) -> Path:
    """The workspace the job built beside ``underlay`` (its ``colcon_list.txt``, ``colcon_build.log`` and
    ``colcon_build.time``: the build's start and end, epoch seconds)."""
    return underlay.parent / "ws"


def attach(root: str) -> Build:
    """The build another process (the xdist controller) started in ``root``."""
    return Build(Path(root), None)


def wait(build: Build, timeout: float = 1800) -> tuple[Path, float, str]:
    """(underlay path, seconds since this process began waiting or started it, the job's output) once the
    underlay and the workspace are built; AssertionError when a step failed or it did not end within ``timeout``."""
    deadline = time.monotonic() + timeout
    while not build.rc_file.exists():
        if build.proc is not None and build.proc.poll() is not None and not build.rc_file.exists():
            break  # killed before it could write its status
        if time.monotonic() > deadline:
            if build.proc is not None:
                build.proc.kill()
            raise AssertionError(f"the underlay + workspace build is still running after {timeout:.0f} s")
        time.sleep(0.5)
    text = build.rc_file.read_text().strip() if build.rc_file.exists() else ""
    rc = int(text) if text.lstrip("-").isdigit() else -1
    out = (build.root / "build.log").read_text(errors="replace")
    assert rc == 0, f"the underlay + workspace build failed ({rc}):\n{out[-6000:]}"
    return build.path, time.monotonic() - build.t0, out


def discard(build: Build) -> None:
    if build.proc is None:
        return  # not ours
    if build.proc.poll() is None:
        build.proc.kill()
        build.proc.wait(30)
    shutil.rmtree(build.root, ignore_errors=True)
