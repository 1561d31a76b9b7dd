#!/bin/sh
# Checks systemd/difluxd.service with systemd-analyze: `verify` (syntax, directives,
# dependencies) and the offline `security` exposure score. The unit's ExecStart binary must
# exist for `verify`, so both run against a scratch root holding a placeholder binary and a
# copy of the host's systemd units. Needs systemd-analyze (Debian package: systemd).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
mkdir -p "$root/usr/local/bin" "$root/etc/systemd/system" "$root/usr/lib"
cp /bin/true "$root/usr/local/bin/difluxd"
cp -r /usr/lib/systemd "$root/usr/lib/"
cp "$here/difluxd.service" "$root/etc/systemd/system/"
systemd-analyze verify --root="$root" /etc/systemd/system/difluxd.service
systemd-analyze security --offline=yes --root="$root" /etc/systemd/system/difluxd.service \
    | tail -n 1
echo "difluxd.service: verify OK"
