# Sourced by setup.sh and ros_underlay.sh (callers define log and die): Debian packages, only those missing.
#   ensure_toolchain PYTHON   cmake, make, a C++ compiler and PYTHON with venv + headers
#   apt_install PKG...        apt-get install (sudo when not root)

apt_install() {
    command -v apt-get >/dev/null || die "missing $* and no apt-get: install them by hand"
    local sudo=""
    [[ $(id -u) -eq 0 ]] || sudo="sudo"
    log "installing Debian packages: $*"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "$@" >/dev/null
}

ensure_toolchain() {
    local needed=()
    command -v cmake >/dev/null || needed+=(cmake)
    command -v make >/dev/null || needed+=(make)
    command -v c++ >/dev/null || needed+=(g++)
    command -v "$1" >/dev/null || needed+=(python3.11 python3.11-venv python3.11-dev)
    [[ ${#needed[@]} -eq 0 ]] || apt_install "${needed[@]}"
}
