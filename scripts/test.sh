#!/usr/bin/env bash
# The project's test command: installs the system tools the tests need, then runs every test.
# Used as is by .ci/run and by anyone on a fresh machine.
set -euo pipefail
cd "$(dirname "$0")/.."

# Debian packages that the tests call (real peers for the protocol tests).
packages=()
for tool in $(cat scripts/test-packages.txt 2>/dev/null | sed 's/#.*//'); do
    bin="${tool%%:*}"
    pkg="${tool##*:}"
    command -v "$bin" >/dev/null 2>&1 || packages+=("$pkg")
done
if [ "${#packages[@]}" -gt 0 ]; then
    echo "installing: ${packages[*]}"
    if [ "$(id -u)" -eq 0 ]; then sudo=""; else sudo="sudo"; fi
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${packages[@]}"
fi

export SQLX_OFFLINE=true
# A station build leaves the simulated instrument out: it must keep compiling.
cargo check -p difluxd --no-default-features --locked
cargo test --workspace --locked "$@"
