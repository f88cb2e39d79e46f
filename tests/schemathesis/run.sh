#!/usr/bin/env bash
# Fuzzes the REST API with schemathesis against api-spec/openapi.yaml (issue 8): starts the
# embedded simulated warehouse on a free loopback port with a throw-away database, waits for
# /api/v1/health, runs `st run` bounded by example count (-n, not time), stops the server.
# Exits non-zero on any 5xx or any response that breaks the schema.
#
#   tests/schemathesis/run.sh            # 50 examples per operation, seed 1
#   ST_EXAMPLES=200 ST_SEED=7 tests/schemathesis/run.sh
#
# Needs target/release/convoy (cargo build --release) and python3 with venv. schemathesis is
# installed from PyPI into ST_VENV (default target/venv-st) on first use.
set -euo pipefail

root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
convoy="${CONVOY_BIN:-$root/target/release/convoy}"
venv="${ST_VENV:-$root/target/venv-st}"
examples="${ST_EXAMPLES:-50}"
seed="${ST_SEED:-1}"
port="${ST_PORT:-$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')}"
checks="${ST_CHECKS:-}"
# Every check, positive_data_acceptance ("schema-valid request rejected") included, except
# where schemathesis.toml (beside this script) says why a schema cannot state the rule.
exclude="${ST_EXCLUDE_CHECKS-}"
config="$root/tests/schemathesis/schemathesis.toml"

[ -x "$convoy" ] || { echo "schemathesis: $convoy missing (cargo build --release)" >&2; exit 2; }
if ! "$venv/bin/python" -c 'import schemathesis' 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q schemathesis
fi

tmp="$(mktemp -d)"
server_pid=""
cleanup() {
    if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
        kill "$server_pid" 2>/dev/null || true
        wait "$server_pid" 2>/dev/null || true
    fi
    rm -rf "$tmp"
}
trap cleanup EXIT

"$convoy" serve --bind "127.0.0.1:$port" --db "$tmp/convoy.db" >"$tmp/server.log" 2>&1 &
server_pid=$!
for _ in $(seq 1 100); do
    if curl -fsS "http://127.0.0.1:$port/api/v1/health" >/dev/null 2>&1; then break; fi
    kill -0 "$server_pid" 2>/dev/null || { cat "$tmp/server.log" >&2; exit 2; }
    sleep 0.1
done
curl -fsS "http://127.0.0.1:$port/api/v1/health" >/dev/null || { echo "server not healthy" >&2; exit 2; }

status=0
# The WebSockets (telemetry, camera) are tested by the Rust suite, not over plain HTTP.
"$venv/bin/python" -c "import sys; from schemathesis.cli import schemathesis as main; sys.argv[0] = \"st\"; main()" --config-file "$config" run api-spec/openapi.yaml \
    --url "http://127.0.0.1:$port" \
    -n "$examples" --seed "$seed" \
    ${checks:+--checks "$checks"} \
    ${exclude:+--exclude-checks "$exclude"} \
    --exclude-path /api/v1/telemetry \
    --exclude-path /api/v1/camera \
    --generation-database none \
    --request-timeout 10 \
    --workers 1 \
    --no-color || status=$?
if ! kill -0 "$server_pid" 2>/dev/null; then
    echo "schemathesis: the server died during the run" >&2
    cat "$tmp/server.log" >&2
    status=1
fi
exit "$status"
