#!/usr/bin/env bash
# A throwaway PostgreSQL server for the tests of the central store (Debian's `postgresql`).
#
#   scripts/postgres.sh start DIR [PORT]   creates a cluster in DIR when it has none, starts it on
#                                          127.0.0.1:PORT (a free port when not given) with TLS,
#                                          and prints DIFLUX_POSTGRES_URL=... (the superuser's
#                                          URL) and DIFLUX_POSTGRES_CA=... (the CA that signed
#                                          the server's certificate) for `eval`
#   scripts/postgres.sh stop DIR           stops it (the cluster stays for another start)
#
# The superuser `postgres` logs in over 127.0.0.1 without a password; every other role with
# its password (SCRAM). The server refuses to run as root, so as root it runs as the user
# `postgres`, which the Debian package creates.
set -euo pipefail

usage() {
    echo "usage: $0 start DIR [PORT] | stop DIR" >&2
    exit 2
}
[ $# -ge 2 ] || usage
command=$1
dir=$2

bin=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1)
if [ -z "$bin" ] || [ ! -x "$bin/initdb" ]; then
    echo "$0: no PostgreSQL server in /usr/lib/postgresql/*/bin (Debian package postgresql)" >&2
    exit 1
fi

# Runs a server program as the cluster's owner.
as_owner() {
    if [ "$(id -u)" -eq 0 ]; then
        runuser -u postgres -- "$@"
    else
        "$@"
    fi
}

# A TCP port of 127.0.0.1 that nothing listens on.
free_port() {
    local port
    for _ in $(seq 1 200); do
        port=$((20000 + RANDOM % 30000))
        if ! (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
            echo "$port"
            return
        fi
    done
    echo "$0: no free port found" >&2
    exit 1
}

# A certificate authority and a server certificate for 127.0.0.1 and localhost, signed by it.
make_certificates() {
    local d=$1
    openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 7 \
        -subj "/CN=difluxd test CA" -keyout "$d/ca.key" -out "$d/ca.pem" \
        -addext "basicConstraints=critical,CA:TRUE" \
        -addext "keyUsage=critical,keyCertSign,cRLSign" 2>/dev/null
    openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
        -subj "/CN=127.0.0.1" -keyout "$d/server.key" -out "$d/server.csr" 2>/dev/null
    printf '%s\n' "subjectAltName=IP:127.0.0.1,DNS:localhost" "basicConstraints=CA:FALSE" \
        "keyUsage=critical,digitalSignature" "extendedKeyUsage=serverAuth" >"$d/server.ext"
    openssl x509 -req -in "$d/server.csr" -CA "$d/ca.pem" -CAkey "$d/ca.key" \
        -CAcreateserial -days 7 -extfile "$d/server.ext" -out "$d/server.crt" 2>/dev/null
    chmod 600 "$d/server.key" "$d/ca.key"
}

case "$command" in
start)
    port=${3:-$(free_port)}
    data="$dir/data"
    mkdir -p "$dir"
    if [ ! -f "$data/PG_VERSION" ]; then
        make_certificates "$dir"
        if [ "$(id -u)" -eq 0 ]; then chown -R postgres "$dir"; fi
        as_owner "$bin/initdb" -D "$data" -U postgres --auth-local=trust --auth-host=scram-sha-256 \
            --encoding=UTF8 --locale=C.UTF-8 >"$dir/initdb.log" 2>&1 || {
            cat "$dir/initdb.log" >&2
            exit 1
        }
        cat >>"$data/postgresql.conf" <<EOF
listen_addresses = '127.0.0.1'
unix_socket_directories = '$dir'
ssl = on
ssl_cert_file = '$dir/server.crt'
ssl_key_file = '$dir/server.key'
fsync = off
max_connections = 200
EOF
        # The superuser without a password over loopback; everyone else with theirs.
        cat >"$data/pg_hba.conf" <<EOF
local all all trust
host all postgres 127.0.0.1/32 trust
host all all 127.0.0.1/32 scram-sha-256
EOF
    fi
    as_owner "$bin/pg_ctl" -D "$data" -o "-p $port" -l "$dir/server.log" -w -t 60 start \
        >/dev/null || {
        cat "$dir/server.log" >&2
        exit 1
    }
    echo "DIFLUX_POSTGRES_URL=postgres://postgres@127.0.0.1:$port/postgres"
    echo "DIFLUX_POSTGRES_CA=$dir/ca.pem"
    ;;
stop)
    as_owner "$bin/pg_ctl" -D "$dir/data" -m fast -w -t 60 stop >/dev/null
    ;;
*)
    usage
    ;;
esac
