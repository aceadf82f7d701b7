#!/usr/bin/env bash
# Contract test: runs `gnrad serve` (with a token, so the auth paths are exercised) and
# checks it against api/openapi.yaml with schemathesis. `positive_data_acceptance` is
# left out: a schema-valid string is not a valid Gn script, and 422 is then correct.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/test-tools.sh schemathesis curl >&2
cargo build --locked --release --bin gnrad

port=18765
token=contract-test-token
log=$(mktemp)
data=$(mktemp -d)
./target/release/gnrad serve --addr "127.0.0.1:$port" --token "$token" --max-patches 5000 --data "$data" >"$log" 2>&1 &
server=$!
# The server is stopped, and waited for, before its data directory is removed.
trap 'kill $server 2>/dev/null || true; wait $server 2>/dev/null || true; rm -rf "$log" "$data"' EXIT
ready=
for _ in $(seq 1 300); do
    curl -fsS "http://127.0.0.1:$port/healthz" >/dev/null 2>&1 && { ready=1; break; }
    sleep 0.1
done
if [ -z "$ready" ]; then
    echo "gnrad serve did not come up:" >&2
    cat "$log" >&2
    exit 1
fi

schemathesis run "http://127.0.0.1:$port/openapi.json" \
    --checks all --exclude-checks positive_data_acceptance \
    -H "Authorization: Bearer $token" \
    --max-examples 50 --request-timeout 20 --seed 1
# The server must have survived everything schemathesis sent.
curl -fsS "http://127.0.0.1:$port/healthz" >/dev/null
echo "contract test passed"
