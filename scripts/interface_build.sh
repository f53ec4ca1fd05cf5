# Shared by build_msgs.sh and build_vision_msgs.sh: build one ROS 2 interface package with CMake
# into the venv prefix, as docs/install.md describes (pip route).
#
#   TAG=build_x; source "$(dirname "${BASH_SOURCE[0]}")/interface_build.sh" "$@"   # sets ROOT VENV PY FORCE
#   build_interface NAME SRC_DIR HASH IMPORT_STMT
# Skips the build when the stamp in .venv/share/NAME/ equals HASH and IMPORT_STMT still runs.

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${AEROTRACK_VENV:-$ROOT/.venv}"
BUILD_ROOT="${AEROTRACK_BUILD_DIR:-$ROOT/build}"  # generated sources and CMake build trees
PY="$VENV/bin/python"
FORCE=0
[[ "${1:-}" == "--force" ]] && FORCE=1

log() { echo "[$TAG] $*"; }
die() { echo "[$TAG] ERROR: $*" >&2; exit 1; }

[[ -x "$PY" ]] || die "no venv python at $PY (run scripts/setup.sh first)"

interface_imports() {  # IMPORT_STMT
    (cd / && env -u PYTHONPATH "$PY" -c "$1" >/dev/null 2>&1)
}

# The ROS wheels' exported CMake files hard-code the wheel build machine's Python include and
# numpy include paths; point them at this venv's (idempotent: a no-op once rewritten).
# Also used by ros_underlay.sh, which makes a venv that colcon builds ROS packages against.
fix_wheel_cmake_paths() {
    local py_inc np_inc
    py_inc="$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
    np_inc="$("$PY" -c 'import numpy; print(numpy.get_include())')"
    [[ -f "$py_inc/Python.h" ]] || die "Python.h missing in $py_inc (Debian: apt-get install python3.11-dev)"
    local cmake_files
    mapfile -t cmake_files < <(grep -rl --include='*.cmake' '/opt/python/cp311-cp311' "$VENV/share" || true)
    if [[ ${#cmake_files[@]} -gt 0 ]]; then
        log "rewriting wheel build paths in ${#cmake_files[@]} CMake files"
        sed -i \
            -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#${np_inc}#g" \
            -e "s#/opt/python/cp311-cp311/include/python3.11#${py_inc}#g" \
            "${cmake_files[@]}"
    fi
}

build_interface() {
    local name="$1" src="$2" hash="$3" import_stmt="$4"
    local build="$BUILD_ROOT/$name" stamp="$VENV/share/$name/$name.build-stamp"
    if [[ $FORCE -eq 0 && -f "$stamp" && "$(cat "$stamp")" == "$hash" ]] && interface_imports "$import_stmt"; then
        log "$name up to date (stamp $hash), skipping build"
        return 0
    fi
    command -v cmake >/dev/null || die "cmake not found (Debian: apt-get install cmake)"
    command -v c++ >/dev/null || die "C++ compiler not found (Debian: apt-get install g++ make)"

    fix_wheel_cmake_paths

    log "configuring $src -> $build"
    rm -rf "$build"
    mkdir -p "$build"
    PATH="$VENV/bin:$PATH" AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" \
        cmake -S "$src" -B "$build" \
        -DCMAKE_INSTALL_PREFIX="$VENV" \
        -DPython3_EXECUTABLE="$PY" \
        -DBUILD_TESTING=OFF \
        -DCMAKE_BUILD_TYPE=Release >"$build/configure.log" 2>&1 \
        || { tail -30 "$build/configure.log" >&2; die "cmake configure failed (log: $build/configure.log)"; }
    log "building ($(nproc) jobs)"
    PATH="$VENV/bin:$PATH" AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" \
        cmake --build "$build" -j "$(nproc)" >"$build/build.log" 2>&1 \
        || { tail -30 "$build/build.log" >&2; die "build failed (log: $build/build.log)"; }
    cmake --install "$build" >"$build/install.log" 2>&1 \
        || { tail -30 "$build/install.log" >&2; die "install failed (log: $build/install.log)"; }

    interface_imports "$import_stmt" || die "$name built but does not import from $PY"
    mkdir -p "$(dirname "$stamp")"
    echo "$hash" >"$stamp"
    log "$name installed into $VENV"
}
