#!/usr/bin/env bash
# The project's test command: installs the system tools the tests need (chromium for the
# status page) and the Python peers some tests compare with, then runs every test.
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
# The PostgreSQL server of the central store's tests (its programs are not on PATH).
ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || packages+=(postgresql)
if [ "${#packages[@]}" -gt 0 ]; then
    install "${packages[@]}"
fi

# The Python peers in a virtual environment inside the build directory, created when
# missing: MagPy (PyPI geomagpy 2.0.2), the Prometheus reference client, whose parser reads
# the daemon's metrics (PyPI prometheus-client 0.26.0), and pymodbus (PyPI 3.16.1), the
# independent Modbus servers of the drivers' peer tests. The tests find it through
# DIFLUX_MAGPY_PYTHON.
target="${CARGO_TARGET_DIR:-$PWD/target}"
venv="$target/magpy-venv"
peers=(geomagpy==2.0.2 prometheus-client==0.26.0 pymodbus==3.16.1)
if ! "$venv/bin/python" -c "import magpy, prometheus_client, pymodbus" >/dev/null 2>&1; then
    if ! "$venv/bin/python" -c "" >/dev/null 2>&1; then
        rm -rf "$venv"
        mkdir -p "$target"
        if ! python3 -m venv "$venv" >/dev/null 2>&1; then
            # Debian's python3 makes virtual environments only with python3-venv.
            rm -rf "$venv"
            install python3-venv
            python3 -m venv "$venv"
        fi
    fi
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "${peers[@]}"
fi
export DIFLUX_MAGPY_PYTHON="$venv/bin/python"

# A throwaway PostgreSQL server for the central store's tests, stopped and removed however
# the tests end; the tests find it through DIFLUX_POSTGRES_URL and DIFLUX_POSTGRES_CA.
pg_dir=$(mktemp -d "${TMPDIR:-/tmp}/difluxd-postgres.XXXXXX")
trap 'bash scripts/postgres.sh stop "$pg_dir" >/dev/null 2>&1 || true; rm -rf "$pg_dir"' EXIT
pg_env=$(bash scripts/postgres.sh start "$pg_dir")
while read -r assignment; do export "$assignment"; done <<<"$pg_env"

export SQLX_OFFLINE=true
# A station build leaves the simulated instrument out: it must keep compiling.
cargo check -p difluxd --no-default-features --locked
cargo test --workspace --locked "$@"
