"""Packaging for aerotrack_ros with pip (editable or not); colcon builds with CMakeLists.txt (same entry points)."""

from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "aerotrack_ros"
README = Path(__file__).with_name("README.md")

setup(
    name=PACKAGE,
    version="0.1.0",
    description="Streaming open-vocabulary video instance segmentation for UAV video (AeroTrack) on ROS 2",
    long_description=README.read_text(encoding="utf-8") if README.exists() else "",
    long_description_content_type="text/markdown",
    license="Apache-2.0",
    python_requires=">=3.11",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"], exclude=["test", "test.*"]),
    # The ament index marker, the package manifest, the parameters files and launch files,
    # where ros2 / ament_index look for them (share/<package>/...), as CMakeLists.txt installs them.
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.py"))),
    ],
    # Runtime dependencies are pinned in requirements.txt (ROS wheels included); none here so
    # that an install into a sourced ROS installation does not pull PyPI copies of ROS.
    install_requires=[],
    # aerotrack-batch / aerotrack-benchmark run their replays on Ray: pip install .[batch]
    extras_require={"batch": ["ray==2.60.0"]},
    zip_safe=True,
    # console_scripts: setup.cfg (shared with the colcon build, CMakeLists.txt)
)
