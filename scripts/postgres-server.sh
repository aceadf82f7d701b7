#!/usr/bin/env bash
# Starts a throwaway PostgreSQL cluster on 127.0.0.1:$PGPORT (default 55432) for the
# tests, installing Debian's server if it is missing, and prints its URL. Stop it with
# `scripts/postgres-server.sh stop`.
set -euo pipefail
port=${PGPORT:-55432}
dir=${PGTEST_DIR:-/tmp/gnrad-pg-$port}

# The newest installed server (a directory with a client only has no `postgres`).
server_bin() {
    for d in $(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -rV); do
        [ -x "$d/postgres" ] && { echo "$d"; return; }
    done
}
bin=$(server_bin)
if [ -z "$bin" ]; then
    bash "$(dirname "$0")/test-tools.sh" postgres >&2
    bin=$(server_bin)
fi

as_pg() {
    # The server refuses to run as root: use the postgres user when we are root.
    if [ "$(id -u)" = 0 ]; then su postgres -s /bin/bash -c "$*"; else bash -c "$*"; fi
}

if [ "${1:-start}" = stop ]; then
    as_pg "'$bin/pg_ctl' -D '$dir' -m fast stop" >&2 || true
    exit 0
fi

if ! as_pg "'$bin/pg_ctl' -D '$dir' status" >/dev/null 2>&1; then
    rm -rf "$dir"
    mkdir -p "$dir"
    [ "$(id -u)" = 0 ] && chown postgres "$dir"
    as_pg "'$bin/initdb' -D '$dir' -U gnrad --auth=trust" >/dev/null
    as_pg "'$bin/pg_ctl' -D '$dir' -l '$dir/server.log' -o \"-p $port -k /tmp -c listen_addresses=127.0.0.1 -c fsync=off\" -w start" >&2
    as_pg "'$bin/createdb' -h 127.0.0.1 -p $port -U gnrad gnrad_test"
fi
echo "postgres://gnrad@127.0.0.1:$port/gnrad_test"
