#!/usr/bin/env bash
# Build the aerotrack_msgs interface package (msg_defs/) and install it into the venv prefix,
# so that `.venv/bin/python -c "from aerotrack_msgs.msg import InstanceArray"` works with no
# environment variables (see /work/shared/ROS_NOTES.md, "A custom interface package").
#
# Usage: bash scripts/build_msgs.sh [--force]
# Idempotent: skips the build when the installed package was built from identical msg_defs/ files
# (hash stamp in .venv/share/aerotrack_msgs/) and still imports.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${AEROTRACK_VENV:-$ROOT/.venv}"
SRC="$ROOT/msg_defs"
BUILD="$ROOT/build/msg_defs"
PY="$VENV/bin/python"
STAMP="$VENV/share/aerotrack_msgs/aerotrack_msgs.build-stamp"
FORCE=0
[[ "${1:-}" == "--force" ]] && FORCE=1

log() { echo "[build_msgs] $*"; }
die() { echo "[build_msgs] ERROR: $*" >&2; exit 1; }

[[ -x "$PY" ]] || die "no venv python at $PY (run scripts/setup.sh first)"
command -v cmake >/dev/null || die "cmake not found (Debian: apt-get install cmake)"
command -v c++ >/dev/null || die "C++ compiler not found (Debian: apt-get install g++ make)"

# Hash of everything that defines the package, plus the interpreter it is built for.
src_hash() {
    (cd "$SRC" && find CMakeLists.txt package.xml msg srv -type f | LC_ALL=C sort | xargs sha256sum
     "$PY" -c 'import sys; print(sys.version)') | sha256sum | cut -d' ' -f1
}
HASH="$(src_hash)"

imports_ok() {
    (cd / && env -u PYTHONPATH "$PY" -c \
        "from aerotrack_msgs.msg import InstanceArray, Instance, Detection, DetectionArray; \
from aerotrack_msgs.srv import SetQuery" >/dev/null 2>&1)
}

if [[ $FORCE -eq 0 && -f "$STAMP" && "$(cat "$STAMP")" == "$HASH" ]] && imports_ok; then
    log "aerotrack_msgs up to date (stamp $HASH), skipping build"
    exit 0
fi

# The ROS wheels' exported CMake files hard-code the wheel build machine's Python include and
# numpy include paths; point them at this venv's (idempotent: a no-op once rewritten).
PY_INC="$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
NP_INC="$("$PY" -c 'import numpy; print(numpy.get_include())')"
[[ -f "$PY_INC/Python.h" ]] || die "Python.h missing in $PY_INC (Debian: apt-get install python3.11-dev)"
mapfile -t CMAKE_FILES < <(grep -rl --include='*.cmake' '/opt/python/cp311-cp311' "$VENV/share" || true)
if [[ ${#CMAKE_FILES[@]} -gt 0 ]]; then
    log "rewriting wheel build paths in ${#CMAKE_FILES[@]} CMake files"
    sed -i \
        -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#${NP_INC}#g" \
        -e "s#/opt/python/cp311-cp311/include/python3.11#${PY_INC}#g" \
        "${CMAKE_FILES[@]}"
fi

log "configuring $SRC -> $BUILD"
rm -rf "$BUILD"
mkdir -p "$BUILD"
export PATH="$VENV/bin:$PATH" AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
cmake -S "$SRC" -B "$BUILD" \
    -DCMAKE_INSTALL_PREFIX="$VENV" \
    -DPython3_EXECUTABLE="$PY" \
    -DBUILD_TESTING=OFF \
    -DCMAKE_BUILD_TYPE=Release >"$BUILD/configure.log" 2>&1 \
    || { tail -30 "$BUILD/configure.log" >&2; die "cmake configure failed (log: $BUILD/configure.log)"; }

log "building ($(nproc) jobs)"
cmake --build "$BUILD" -j "$(nproc)" >"$BUILD/build.log" 2>&1 \
    || { tail -30 "$BUILD/build.log" >&2; die "build failed (log: $BUILD/build.log)"; }
cmake --install "$BUILD" >"$BUILD/install.log" 2>&1 \
    || { tail -30 "$BUILD/install.log" >&2; die "install failed (log: $BUILD/install.log)"; }

imports_ok || die "aerotrack_msgs built but does not import from $PY"
mkdir -p "$(dirname "$STAMP")"
echo "$HASH" >"$STAMP"
log "aerotrack_msgs installed into $VENV"
