#!/usr/bin/env bash
# Browser test: the web page at `/` in headless Chromium (Debian's package), driven by
# playwright-core (pinned in tests/browser/package-lock.json), against two real
# `gnrad serve`s on free ports: one open, one with a token. See tests/browser/ui.test.mjs.
# Screenshots and the downloaded PNG are left in target/browser/.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD

bash scripts/test-tools.sh chromium playwright curl
cargo build --locked --release --bin gnrad

artefacts=$root/target/browser
rm -rf "$artefacts"
mkdir -p "$artefacts"
work=$(mktemp -d)
pids=()
cleanup() {
    for pid in "${pids[@]}"; do
        kill "$pid" 2>/dev/null || true
    done
    for pid in "${pids[@]}"; do
        wait "$pid" 2>/dev/null || true
    done
    rm -rf "$work"
}
trap cleanup EXIT

free_port() {
    python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()'
}

# Each server runs in a directory of its own, so its job store starts empty.
start() { # NAME PORT [ARGS...]
    local name=$1 port=$2
    shift 2
    mkdir -p "$work/$name"
    (cd "$work/$name" && exec env -u GNRAD_TOKEN "$root/target/release/gnrad" serve \
        --addr "127.0.0.1:$port" --workers 2 "$@" >"$artefacts/server-$name.log" 2>&1) &
    pids+=($!)
    for _ in $(seq 1 100); do
        curl -fsS "http://127.0.0.1:$port/healthz" >/dev/null 2>&1 && return 0
        sleep 0.1
    done
    echo "gnrad serve ($name) did not start; its log:" >&2
    cat "$artefacts/server-$name.log" >&2
    return 1
}

port=$(free_port)
start open "$port"
token_port=$(free_port)
token=browser-test-token
start token "$token_port" --token "$token"

started=$(date +%s)
(
    cd tests/browser
    GNRAD_URL="http://127.0.0.1:$port" GNRAD_TOKEN_URL="http://127.0.0.1:$token_port" GNRAD_TOKEN="$token" \
        ARTEFACTS="$artefacts" SCENES="$root/scenes" \
        node --test --test-concurrency=1 --test-reporter=spec ui.test.mjs
)
echo "browser test passed in $(($(date +%s) - started)) s; screenshots in target/browser/"
