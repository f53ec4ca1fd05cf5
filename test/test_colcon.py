"""The repository as a ROS 2 package set: manifests, the pip underlay, and a plain `colcon build`.

The slow tests use a ROS 2 Jazzy underlay made from the pip wheels with scripts/ros_underlay.sh and a
workspace holding a fresh `git clone` of this repository built with a plain `colcon build` (both once per
test session, in the background from the start: test/underlay_build.py, conftest.py), and run the
installed node, player and recorder over DDS.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from aerotrack_msgs.msg import InstanceArray
from catkin_pkg.package import parse_package
from test_ros_common import Client, domain_env, stop, wait_until
from underlay_build import clean_env, workspace_of

from aerotrack_ros import messages
from aerotrack_ros.bag import open_bag

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / "bags" / "raw_short.mcap"
FRAMES = 12  # images in BAG

# Third-party top-level imports of aerotrack_ros/ and launch/ → the package.xml key that provides them.
# None: provided otherwise (reason given). A new import must be added here and to package.xml.
IMPORT_KEYS: dict[str, str | None] = {
    "rclpy": "rclpy", "rcl_interfaces": "rcl_interfaces", "std_msgs": "std_msgs", "sensor_msgs": "sensor_msgs",
    "diagnostic_msgs": "diagnostic_msgs", "builtin_interfaces": "builtin_interfaces",
    "ament_index_python": "ament_index_python", "launch": "launch", "launch_ros": "launch_ros",
    "numpy": "python3-numpy", "scipy": "python3-scipy", "cv2": "python3-opencv", "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm", "rosbags": "python3-rosbags-pip",
    "mcap": "mcap-ros2-support",  # the rosdep key's pip package depends on mcap
    "pymap3d": "python3-pymap3d",  # geo-referenced tracks (ENU <-> WGS84)
    "numba": "python3-numba",  # the geo outputs' compiled per-track arithmetic (aerotrack_ros/geo/kernels.py)
    "aerotrack_msgs": None,  # built by this package (CMakeLists.txt adds msg_defs/)
    "pycocotools": None,  # no rosdep key: docs/install.md installs it with pip
    # model back-ends, optional (requirements-models.txt, `scripts/setup.sh --models`)
    "torch": None, "transformers": None, "ultralytics": None,
    "ray": None,  # aerotrack-batch / aerotrack-benchmark, optional (pip extra [batch])
}


def third_party_imports() -> dict[str, str]:
    """Top-level module → one file importing it, for every non-stdlib, non-project import."""
    found: dict[str, str] = {}
    for f in sorted([*(ROOT / "aerotrack_ros").rglob("*.py"), *(ROOT / "launch").glob("*.py")]):
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top not in ("aerotrack_ros", "__future__"):
                    found.setdefault(top, str(f.relative_to(ROOT)))
    return found


def test_manifests_valid_and_one_build_for_both_packages() -> None:
    root = parse_package(str(ROOT))
    msgs = parse_package(str(ROOT / "msg_defs"))
    for pkg in (root, msgs):
        pkg.validate()  # raises InvalidPackage with the reason
    assert (root.name, msgs.name) == ("aerotrack_ros", "aerotrack_msgs")
    assert root.version == msgs.version == "0.1.0"
    assert 'version="0.1.0"' in (ROOT / "setup.py").read_text()
    # colcon never discovers msg_defs/ (inside a package), so the root's CMake build must build it
    assert root.get_build_type() == "ament_cmake" and msgs.get_build_type() == "ament_cmake"
    assert "add_subdirectory(msg_defs)" in (ROOT / "CMakeLists.txt").read_text()
    assert [g.name for g in msgs.member_of_groups] == ["rosidl_interface_packages"]
    # whatever aerotrack_msgs needs, the root declares (rosdep only reads the root's manifest)
    root_build = {d.name for d in root.build_depends + root.buildtool_depends}
    root_exec = {d.name for d in root.exec_depends}
    assert {d.name for d in msgs.build_depends + msgs.buildtool_depends} <= root_build
    assert {d.name for d in msgs.exec_depends} <= root_exec
    assert "aerotrack_msgs" not in root_exec | root_build  # no such rosdep key nor workspace package


def test_package_xml_declares_every_import() -> None:
    declared = {d.name for d in parse_package(str(ROOT)).exec_depends}
    imports = third_party_imports()
    unknown = {m: f for m, f in imports.items() if m not in IMPORT_KEYS}
    assert not unknown, f"imports with no package.xml key in IMPORT_KEYS: {unknown}"
    missing = {m: IMPORT_KEYS[m] for m in imports if IMPORT_KEYS[m] and IMPORT_KEYS[m] not in declared}
    assert not missing, f"package.xml lacks exec_depend for {missing}"
    # the scan sees the code's real imports (it would pass vacuously on an empty result)
    assert {"rclpy", "numpy", "cv2", "rosbags", "mcap", "launch_ros", "ament_index_python"} <= set(imports)


def _fake_prefix(tmp: Path, marker: str) -> Path:
    """An ament prefix holding an aerotrack_msgs whose InstanceArray.msg ends with ``marker``."""
    share = tmp / "share"
    (share / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (share / "ament_index" / "resource_index" / "packages" / "aerotrack_msgs").touch()
    shutil.copytree(ROOT / "msg_defs" / "msg", share / "aerotrack_msgs" / "msg")
    with open(share / "aerotrack_msgs" / "msg" / "InstanceArray.msg", "a") as fh:
        fh.write(f"\n# {marker}\n")
    return tmp


def test_msgdefs_found_through_ament_index(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    prefix = _fake_prefix(tmp_path, "from the fake prefix")
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{tmp_path / 'nothing'}{os.pathsep}{prefix}")
    messages.aerotrack_msgdefs.cache_clear()
    try:
        assert messages.msg_dirs()[0] == prefix / "share" / "aerotrack_msgs" / "msg"
        assert messages.aerotrack_msgdefs()[messages.INSTANCES_TYPE].endswith("# from the fake prefix\n")
        assert set(messages.aerotrack_msgdefs()) == {f"aerotrack_msgs/msg/{p.stem}"
                                                    for p in (ROOT / "msg_defs" / "msg").glob("*.msg")}
    finally:
        messages.aerotrack_msgdefs.cache_clear()


@pytest.mark.parametrize("ament", ["unset", "without_aerotrack_msgs", "no_ament_index_python"])
def test_msgdefs_fall_back_without_ament_index(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, ament: str) -> None:
    if ament == "unset":
        monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    elif ament == "without_aerotrack_msgs":
        (tmp_path / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
        monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    else:
        monkeypatch.setenv("AMENT_PREFIX_PATH", str(_fake_prefix(tmp_path, "never read")))
        monkeypatch.setitem(sys.modules, "ament_index_python.packages", None)  # import raises ImportError
    messages.aerotrack_msgdefs.cache_clear()
    try:
        dirs = messages.msg_dirs()
        assert dirs and all(tmp_path not in d.parents for d in dirs)
        assert dirs[-1] == ROOT / "msg_defs" / "msg"
        text = messages.aerotrack_msgdefs()[messages.INSTANCES_TYPE]
        assert text == (dirs[0] / "InstanceArray.msg").read_text() and "never read" not in text
    finally:
        messages.aerotrack_msgdefs.cache_clear()


def test_underlay_script_refuses_bad_targets(tmp_path: Path) -> None:
    script = ROOT / "scripts" / "ros_underlay.sh"
    r = subprocess.run(check=False, args=["bash", str(script)], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "usage: bash scripts/ros_underlay.sh DIR" in r.stderr
    (tmp_path / "precious.txt").write_text("keep me")
    r = subprocess.run(check=False, args=["bash", str(script), str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "is not a venv: refusing" in r.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["precious.txt"]  # nothing written, nothing lost
    r = subprocess.run(check=False, args=["bash", str(script), "a", "b"], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "exactly one argument" in r.stderr


# ------------------------------------------------------------------ slow: underlay + colcon workspace

@dataclass
class Workspace:
    underlay: Path
    ws: Path
    timings: dict[str, float]

    @property
    def install(self) -> Path:
        return self.ws / "install"

    @property
    def scripts(self) -> Path:
        return self.install / "aerotrack_ros" / "lib" / "aerotrack_ros"

    def script(self, body: str) -> str:
        """A bash script running ``body`` with the underlay and the workspace sourced."""
        return f"source '{self.underlay}/setup.bash' && source '{self.install}/setup.bash' && {body}"

    def run(self, body: str, timeout: float = 120, **env: str) -> subprocess.CompletedProcess:
        return subprocess.run(check=False, args=["bash", "-c", self.script(body)], cwd=self.ws, env=clean_env(**env),
                              capture_output=True, text=True, timeout=timeout)

    def spawn(self, body: str, log: Path, **env: str) -> subprocess.Popen:
        fh = open(log, "w")  # noqa: SIM115 - lives as long as the process
        return subprocess.Popen(["bash", "-c", self.script(f"exec {body}")], cwd=self.ws, env=clean_env(**env),
                                stdout=fh, stderr=subprocess.STDOUT)


def _timed_run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float) -> tuple[float, str]:
    t0 = time.monotonic()
    r = subprocess.run(check=False, args=cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    out = r.stdout + r.stderr
    assert r.returncode == 0, f"{' '.join(cmd)} failed ({r.returncode}):\n{out[-6000:]}"
    return time.monotonic() - t0, out


@pytest.fixture(scope="module")
def workspace(underlay: tuple[Path, float]) -> Iterator[Workspace]:
    """ws/src/aerotrack_ros = a clean clone of this repository's HEAD, built with a plain `colcon build`
    (by the background job that made the underlay: test/underlay_build.py; here its outputs are checked)."""
    ul, ul_secs = underlay
    ws = workspace_of(ul)
    listed = (ws / "colcon_list.txt").read_text()
    assert listed.split() == ["aerotrack_ros", "src/aerotrack_ros", "(ros.ament_cmake)"], listed
    out = (ws / "colcon_build.log").read_text()
    assert "1 package finished" in out, out[-3000:]
    t0, t1 = map(float, (ws / "colcon_build.time").read_text().split())
    timings = {"underlay_and_workspace_s": round(ul_secs, 1), "colcon_build_s": round(t1 - t0, 1)}
    print(f"\ncolcon workspace timings: {timings}")
    yield Workspace(ul, ws, timings)


@pytest.mark.slow
def test_underlay_idempotent_and_standalone(underlay: tuple[Path, float]) -> None:
    ul, _ = underlay
    _, out = _timed_run(["bash", str(ROOT / "scripts" / "ros_underlay.sh"), str(ul)], ROOT, clean_env(), 600)
    assert "requirements up to date" in out and "pip install" not in out
    assert not (ul / "share" / "aerotrack_msgs").exists()  # this project is not in the underlay
    body = (f"source '{ul}/setup.bash' && source '{ul}/setup.bash' && echo $AMENT_PREFIX_PATH && "
            "command -v colcon python && python -c 'import aerotrack_ros' 2>/dev/null || echo no-aerotrack")
    r = subprocess.run(check=False, args=["bash", "-c", body],
                       cwd="/", env=clean_env(), capture_output=True, text=True, timeout=60)
    lines = r.stdout.split()
    assert lines == [str(ul), str(ul / "bin" / "colcon"), str(ul / "bin" / "python"), "no-aerotrack"], r.stdout


@pytest.mark.slow
def test_colcon_install_space(workspace: Workspace, tmp_path: Path) -> None:
    w = workspace
    r = w.run("cd / && python -c 'import aerotrack_ros, aerotrack_msgs.msg, ament_index_python.packages as a; "
              "print(aerotrack_ros.__file__); print(aerotrack_msgs.msg.__file__); "
              "print(a.get_package_share_directory(\"aerotrack_msgs\")); "
              "print(a.get_package_share_directory(\"aerotrack_ros\"))'")
    assert r.returncode == 0, r.stderr
    files = [Path(x) for x in r.stdout.split()]
    assert len(files) == 4
    for f in files:
        assert w.install in f.parents, f"{f} is not in the install space"
    assert "site-packages" in files[0].parts and "site-packages" in files[1].parts
    msgs_share, ros_share = files[2], files[3]
    for kind in ("msg", "srv"):
        src = sorted((ROOT / "msg_defs" / kind).glob(f"*.{kind}"))
        assert src and [(p.name, p.read_text()) for p in src] == [
            (p.name, p.read_text()) for p in sorted((msgs_share / kind).glob(f"*.{kind}"))]
    assert (ros_share / "config" / "aerotrack.yaml").read_text() == (ROOT / "config" / "aerotrack.yaml").read_text()
    assert (ros_share / "launch" / "aerotrack.launch.py").is_file()
    layout = "foxglove_ground_station.json"  # the Foxglove layout docs/node.md points to
    assert (ros_share / "config" / layout).read_text() == (ROOT / "config" / layout).read_text()
    installed = sorted(p.name for p in w.scripts.iterdir())
    cfg = (ROOT / "setup.cfg").read_text()
    assert installed and all(f"{name} = aerotrack_ros." in cfg for name in installed)
    assert {"aerotrack-node", "aerotrack-play", "aerotrack-record", "aerotrack-replay"} <= set(installed)
    # the installed entry point runs: --help (no ROS started) ...
    r = w.run(f"'{w.scripts}/aerotrack-node' --help")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "--ros-args" in r.stdout and "~/instances" in r.stdout and "Traceback" not in r.stdout + r.stderr
    # ... and the node starts with ROS arguments: it advertises its output, stops on SIGINT
    domain, _ = domain_env()
    node = w.spawn(f"'{w.scripts}/aerotrack-node' --ros-args -p query:=car", tmp_path / "node.log",
                   ROS_DOMAIN_ID=str(domain))
    client = Client(domain)
    try:
        wait_until(lambda: client.node.count_publishers("/aerotrack/instances") >= 1 or node.poll() is not None,
                   60, "the installed node's /aerotrack/instances publisher")
        assert node.poll() is None, _logs(tmp_path)
    finally:
        client.close()
        code = stop(node)
    assert code == 0 and "Traceback" not in (tmp_path / "node.log").read_text(), _logs(tmp_path)
    # the underlay provides vision_msgs and foxglove_msgs, as rosdep would: every output is published
    assert "not published" not in (tmp_path / "node.log").read_text(), _logs(tmp_path)


COLCON_TESTS = ("test_config", "test_lia", "test_msgs_build", "test_results")  # CMakeLists.txt's fast subset


@pytest.mark.slow
def test_colcon_test_runs_the_declared_subset(workspace: Workspace) -> None:
    """``colcon test && colcon test-result --verbose`` in the workspace: the subset ran, against the
    install space, and every test passed (colcon test-result exits non-zero on a failure)."""
    r = workspace.run("colcon test --packages-select aerotrack_ros && colcon test-result --verbose --all",
                      timeout=900)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-6000:]
    m = re.search(r"Summary: (\d+) tests?, (\d+) errors?, (\d+) failures?, (\d+) skipped", out)
    assert m, out[-3000:]
    total, errors, failures, _ = map(int, m.groups())
    assert total >= 50 and errors == failures == 0, out[-3000:]
    results = workspace.ws / "build" / "aerotrack_ros" / "test_results" / "aerotrack_ros"
    assert sorted(p.name for p in results.glob("*.xunit.xml")) == sorted(f"{t}.xunit.xml" for t in COLCON_TESTS)


def _logs(d: Path) -> str:
    return "\n".join(f"--- {p.name}\n{p.read_text()}" for p in sorted(d.glob("*.log")))


def _ids(msgs: list) -> list[list[tuple[int, str]]]:
    return [sorted((i.global_id, i.label) for i in m.instances) for m in msgs]


@pytest.mark.slow
def test_colcon_node_play_record(workspace: Workspace, tmp_path: Path) -> None:
    """The installed node, player and recorder over DDS: every frame of the bag comes out and is recorded."""
    w = workspace
    domain, _ = domain_env()
    dom = {"ROS_DOMAIN_ID": str(domain)}
    rec_out = tmp_path / "rec.mcap"
    t0 = time.monotonic()
    node = w.spawn(f"'{w.scripts}/aerotrack-node' --ros-args -p query:=car -p image_qos.reliability:=reliable "
                   "-p image_qos.depth:=200 -p queue_size:=200 -p recognizer.wait_s:=5.0", tmp_path / "node.log", **dom)
    # --reliable: exact counts need it; the recorder's automatic choice can see the topic before its
    # publisher's QoS and pick best_effort
    rec = w.spawn(f"'{w.scripts}/aerotrack-record' -o '{rec_out}' --reliable /aerotrack/instances",
                  tmp_path / "rec.log", **dom)
    client = Client(domain)
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        try:
            wait_until(lambda: client.node.count_subscribers("/aerotrack/instances") >= 2
                       and client.node.count_publishers("/aerotrack/instances") >= 1, 60, "node and recorder")
            wait_until(lambda: client.node.count_subscribers("/camera/image_raw") >= 1, 30, "the node's image input")
            # not the bag's /aerotrack/query: the node keeps query:=car, as the replay below (explicit query wins)
            play = w.spawn(f"'{w.scripts}/aerotrack-play' '{BAG}' --topics /camera/image_raw /detections --reliable "
                           "--wait-subscribers 30 --settle 5", tmp_path / "play.log", **dom)
            assert play.wait(120) == 0
            assert f"/camera/image_raw={FRAMES}" in (tmp_path / "play.log").read_text()
            wait_until(lambda: len(got) >= FRAMES, 60, f"{FRAMES} instance arrays")
        except AssertionError:
            print(_logs(tmp_path))
            raise
        # the recorder drains what its middleware holds when stopped (all 12 reached this client first)
        assert stop(rec) == 0, _logs(tmp_path)
    finally:
        client.close()
        node_code = stop(node)
        stop(rec)
    w.timings["node_play_record_s"] = round(time.monotonic() - t0, 1)
    print(f"\ncolcon workspace timings: {w.timings}")
    assert node_code == 0, _logs(tmp_path)
    assert f"recorded {FRAMES} messages" in (tmp_path / "rec.log").read_text(), _logs(tmp_path)
    with open_bag(rec_out) as r:
        recorded = [m.msg for m in r.messages(["/aerotrack/instances"])]
    with open_bag(BAG) as r:
        stamps = [m.msg.header.stamp for m in r.messages(["/camera/image_raw"])]
    assert len(recorded) == len(got) == FRAMES
    assert [m.frame_index for m in recorded] == list(range(FRAMES))
    assert [(m.header.stamp.sec, m.header.stamp.nanosec) for m in recorded] == [(s.sec, s.nanosec) for s in stamps]
    assert all(m.instances for m in recorded)  # cars are tracked in every frame
    assert {i.label for m in recorded for i in m.instances} == {"car"}  # the node's query, not the bag's
    # the installed offline replay gives the same ids per frame as the live node
    out = tmp_path / "offline.mcap"
    r = w.run(f"'{w.scripts}/aerotrack-replay' '{BAG}' --output '{out}' --ytvis '{tmp_path / 'offline.json'}' "
              "--no-progress -p query:=car", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    with open_bag(out) as rb:
        offline = [m.msg for m in rb.messages(["/aerotrack/instances"])]
    assert _ids(recorded) == _ids(offline)
