#!/usr/bin/env bash
# The project's test command: installs the system tools the tests need and MagPy, the peer
# some tests compare with, then runs every test.
# Used as is by .ci/run and by anyone on a fresh machine.
set -euo pipefail
cd "$(dirname "$0")/.."

# Installs Debian packages (as root, or through sudo).
install() {
    echo "installing: $*"
    if [ "$(id -u)" -eq 0 ]; then sudo=""; else sudo="sudo"; fi
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "$@"
}

# Debian packages that the tests call (real peers for the protocol tests).
packages=()
for tool in $(cat scripts/test-packages.txt 2>/dev/null | sed 's/#.*//'); do
    bin="${tool%%:*}"
    pkg="${tool##*:}"
    command -v "$bin" >/dev/null 2>&1 || packages+=("$pkg")
done
if [ "${#packages[@]}" -gt 0 ]; then
    install "${packages[@]}"
fi

# MagPy (PyPI geomagpy 2.0.2) in a virtual environment inside the build directory, created
# when missing; the tests find it (and pymodbus, installed below) through DIFLUX_MAGPY_PYTHON.
target="${CARGO_TARGET_DIR:-$PWD/target}"
venv="$target/magpy-venv"
if ! "$venv/bin/python" -c "import magpy" >/dev/null 2>&1; then
    rm -rf "$venv"
    mkdir -p "$target"
    if ! python3 -m venv "$venv" >/dev/null 2>&1; then
        # Debian's python3 makes virtual environments only with python3-venv.
        rm -rf "$venv"
        install python3-venv
        python3 -m venv "$venv"
    fi
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check geomagpy==2.0.2
fi
# pymodbus (PyPI 3.16.1) in the same environment: the independent Modbus servers that the
# drivers' peer tests (crates/diflux-devices/tests/pymodbus/) talk to.
if ! "$venv/bin/python" -c "import pymodbus" >/dev/null 2>&1; then
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check pymodbus==3.16.1
fi
export DIFLUX_MAGPY_PYTHON="$venv/bin/python"

export SQLX_OFFLINE=true
# A station build leaves the simulated instrument out: it must keep compiling.
cargo check -p difluxd --no-default-features --locked
cargo test --workspace --locked "$@"
