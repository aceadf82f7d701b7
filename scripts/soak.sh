#!/usr/bin/env bash
# Soak: load and fault checks against a real `gnrad serve`, each printing one line,
# `HELD name: figures`, `FAILED name: what happened` or `SKIPPED name: why`, then a
# summary; the exit status is 1 when any check failed. About one minute on a quiet 2-core machine.
#
#   bash scripts/soak.sh                      # every check, on the release build
#   bash scripts/soak.sh kill-9 full-disk     # some checks, by name
#   GNRAD_BIN=/path/to/gnrad bash scripts/soak.sh
#
# Each check starts its own server(s) on a free port with a fresh data directory and
# short limits: --header-timeout 2 --idle-timeout 5 --body-timeout 5 --shutdown-timeout 3
# --max-connections 200 (flags this binary lacks are left out, and the checks that rely
# on them fail saying so). The clients are Python 3's standard library (scripts/soak/).
#
#   slow-headers      20 clients sending their headers a byte a second are closed by the
#                     header timeout; /healthz answers meanwhile
#   idle-connections  300 keep-alive connections against --max-connections 200: at most
#                     200 served, /healthz answers a new connection within the idle
#                     timeout + 3 s, the idle ones are closed after the idle timeout
#   script-memory     `set a <500,000 x's>; set b0 $a ... set b4999 $a` (and a 1 MB
#                     variant) gets 413/422 with the server's peak RSS (VmHWM) under
#                     200 MB; a client that hangs up mid-parse leaves the server idle
#                     2-4 s later (a server passing 1 GB is killed, and the check fails)
#   body-413          an 8 MiB body written whole before reading gets its 413, 10 of 10
#   event-streams     1,000 event streams on a running job (--max-event-streams 1000,
#                     20 more get 503) while 16 pollers poll its status, two workers
#                     solving: p50/p99 of the polls, p99 under 20 ms
#   submit-burst      2,000 submissions: only 202 and 429 (with Retry-After), no reset,
#                     no 5xx
#   kill-9            kill -9 mid-solve five times, restarting on the same data: every
#                     job is there and final; the job killed in every run fails after
#                     --max-attempts 3
#   sigterm           SIGTERM with a half-sent header and a half-sent body open (read
#                     timeouts 600 s): exits within --shutdown-timeout + 4 s; the running
#                     job is queued again after a restart
#   full-disk         a 64 MB tmpfs as the data directory (needs `mount`, i.e. root;
#                     else SKIPPED), filled: /readyz 503, /healthz 200, submissions 503
#                     with Retry-After, DELETE of a finished job 204, no warning logged
#                     more than 5 times; after freeing the space, ready and solving again
#   bad-database      a corrupt gnrad.sqlite3, and a used data directory whose database
#                     was removed or truncated: gnrad serve exits non-zero, naming it
#
# Knobs (environment): GNRAD_BIN (skip the build, use this binary), SOAK_KEEP=1 (keep
# the scratch directory: servers' logs and data), SOAK_HEADER_TIMEOUT, SOAK_IDLE_TIMEOUT,
# SOAK_BODY_TIMEOUT, SOAK_SHUTDOWN_TIMEOUT, SOAK_MAX_CONNECTIONS, SOAK_SLOW_CLIENTS,
# SOAK_IDLE_CONNECTIONS, SOAK_RSS_BOUND_MB, SOAK_RSS_ABORT_MB, SOAK_413_TRIES,
# SOAK_STREAMS, SOAK_POLLERS, SOAK_POLL_SECONDS, SOAK_P99_MS, SOAK_BURST, SOAK_KILLS,
# SOAK_SHUTDOWN_MARGIN, SOAK_TMPFS_MB, SOAK_FULL_SECONDS, SOAK_LOG_REPEATS, SOAK_RUST_LOG (the
# servers' RUST_LOG, default info).
set -euo pipefail
cd "$(dirname "$0")/.."

if [ -z "${GNRAD_BIN:-}" ]; then
    cargo build --locked --release --bin gnrad >&2
    GNRAD_BIN=${CARGO_TARGET_DIR:-target}/release/gnrad
fi
# The clients hold over a thousand sockets at once.
ulimit -n "$(ulimit -Hn)" 2>/dev/null || ulimit -n 4096 2>/dev/null || true
exec python3 scripts/soak/main.py "$GNRAD_BIN" "$@"
