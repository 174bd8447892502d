#!/usr/bin/env bash
# Set up manualbot on a fresh machine and run it or its tests.
#   ./dev.sh demo   - set up, then run the main job (manualbot demo)
#   ./dev.sh test   - set up with the test hooks (cargo feature test-hooks), then run every
#                     test (cargo test --workspace, pytest)
#   ./dev.sh setup  - set up only
# Setting up: Debian packages the project needs (when missing), a virtualenv in .venv, every
# Python dependency, and the Rust extension built in release mode.
set -euo pipefail
cd "$(dirname "$0")"

VENV=.venv
PY="$VENV/bin/python"
# Debian packages: headless OpenGL for MuJoCo's offscreen renderer (EGL, software llvmpipe).
APT_PACKAGES=(libegl1 libgl1-mesa-dri libgles2 libosmesa6)

log() { printf '\033[1m[dev.sh]\033[0m %s\n' "$*"; }

install_apt_packages() {
    local missing=()
    for pkg in "${APT_PACKAGES[@]}"; do
        dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
    done
    if ((${#missing[@]})); then
        log "installing Debian packages: ${missing[*]}"
        local sudo=""
        [ "$(id -u)" -eq 0 ] || sudo="sudo"
        $sudo apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >/dev/null
    fi
}

# $1: extra arguments for maturin's build (the test command's "--features test-hooks").
setup() {
    local build_args="${1:-}"
    install_apt_packages
    if [ ! -x "$PY" ]; then
        log "creating virtualenv $VENV"
        python3 -m venv "$VENV"
    fi
    "$PY" -m pip install -q --upgrade pip
    "$PY" -m pip install -q "maturin>=1.9,<2"
    log "building the Rust extension (release) and installing manualbot with its dependencies"
    # The 'distributed' extra (Ray) is optional for users; the tests exercise it.
    "$PY" -m pip install -q --no-build-isolation \
        ${build_args:+"--config-settings=maturin.build-args=$build_args"} -e ".[test,distributed]"
}

case "${1:-}" in
    setup)
        setup
        ;;
    demo)
        setup
        shift
        "$VENV/bin/manualbot" demo "$@"
        ;;
    test)
        # The tests call hooks the product build leaves out (crates/manualbot-py/src/test_hooks.rs).
        setup "--features test-hooks"
        log "cargo test --workspace"
        cargo test --workspace --release
        log "pytest"
        "$PY" -m pytest "${@:2}"
        ;;
    *)
        echo "usage: ./dev.sh demo | test | setup" >&2
        exit 2
        ;;
esac
