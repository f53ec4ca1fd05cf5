#!/usr/bin/env bash
# Build the aerotrack_msgs interface package (msg_defs/) and install it into the venv prefix,
# so that `.venv/bin/python -c "from aerotrack_msgs.msg import InstanceArray"` works with no
# environment variables (docs/install.md: the wheels' CMake exports are rewritten to this venv).
#
# Usage: bash scripts/build_msgs.sh [--force]
# Idempotent: skips the build when the installed package was built from identical msg_defs/ files
# (hash stamp in .venv/share/aerotrack_msgs/) and still imports.
set -euo pipefail

TAG=build_msgs
# shellcheck source=interface_build.sh
source "$(dirname "${BASH_SOURCE[0]}")/interface_build.sh" "$@"
SRC="$ROOT/msg_defs"
# Hash of everything that defines the package, plus the interpreter it is built for.
HASH="$( (cd "$SRC" && find CMakeLists.txt package.xml msg srv -type f | LC_ALL=C sort | xargs sha256sum
          "$PY" -c 'import sys; print(sys.version)') | sha256sum | cut -d' ' -f1)"
build_interface aerotrack_msgs "$SRC" "$HASH" \
    "from aerotrack_msgs.msg import InstanceArray, Instance, Detection, DetectionArray, TrackArray, GeoTrackArray; from aerotrack_msgs.srv import SetQuery"
