#!/usr/bin/env bash
# Installs what the tests beyond `cargo test` need, with the versions pinned here: the
# programs only if missing, playwright-core always (`npm ci` from its lock file).
# `test-tools.sh [postgres] [curl] [schemathesis] [chromium] [playwright]`, no argument
# for all of them. Debian's packages need root; the rest install as the user.
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -gt 0 ] || set -- postgres curl schemathesis chromium playwright

SCHEMATHESIS=4.32.5

has_postgres_server() { ls /usr/lib/postgresql/*/bin/postgres >/dev/null 2>&1; }

debian=()
for tool in "$@"; do
    case $tool in
        postgres) has_postgres_server || debian+=(postgresql) ;;
        curl) command -v curl >/dev/null 2>&1 || debian+=(curl) ;;
        chromium) command -v chromium >/dev/null 2>&1 || debian+=(chromium) ;;
        schemathesis | playwright) ;;
        *) echo "test-tools.sh: unknown tool '$tool'" >&2; exit 2 ;;
    esac
done
if [ ${#debian[@]} -gt 0 ]; then
    export DEBIAN_FRONTEND=noninteractive
    # One apt run at a time: the scripts may be called side by side.
    exec 9>/tmp/gnrad-test-tools.lock
    flock 9
    apt-get update -qq
    apt-get install -y -qq "${debian[@]}"
    flock -u 9
fi
for tool in "$@"; do
    case $tool in
        schemathesis)
            command -v schemathesis >/dev/null 2>&1 ||
                python3 -m pip install --quiet --disable-pip-version-check "schemathesis==$SCHEMATHESIS" ;;
        playwright)
            # playwright-core, pinned in tests/browser/package-lock.json.
            (cd tests/browser && npm ci --no-audit --no-fund --loglevel=error) ;;
    esac
done
