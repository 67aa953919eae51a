#!/usr/bin/env bash
# The same decide load against fechner serve and against a FastAPI + numpy peer
# (bench/peer/app.py, uvicorn with one worker per core), in one run, on the same
# library (policies/fig5.json): prints requests/s and latency of both and their ratio.
# Decide with one spec runs with both weight caches on; decide with a new horizon every
# request, with both caches off (every request computes its weights).
#
# Usage: bench/peer.sh
# Environment: THREADS (2), CONNECTIONS (64), DURATION (seconds, 10), PEER_VENV
#              (a directory for the venv; default bench/peer/.venv), CARGO_TARGET_DIR,
#              SKIP_BUILD (unset).
set -euo pipefail

THREADS="${THREADS:-2}"
CONNECTIONS="${CONNECTIONS:-64}"
DURATION="${DURATION:-10}"
export FECHNER_LIBRARY=fig5
export DECIDE_STATE="0,0"

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"
venv="${PEER_VENV:-$here/peer/.venv}"
workers="$(nproc)"

command -v wrk >/dev/null 2>&1 || { echo "wrk is needed (apt-get install wrk; bench/load.sh installs it)" >&2; exit 2; }
if [[ ! -x "$venv/bin/uvicorn" ]]; then
  echo "installing the peer into $venv (fastapi, uvicorn, numpy, scipy)" >&2
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check fastapi uvicorn numpy scipy
fi

# shellcheck source=bench/common.sh
source "$here/common.sh"
release_binary

work="$(mktemp -d)"
pids=()
cleanup() {
  stop_pids "${pids[@]}"
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM



mkdir -p "$work/policies"
cp "$repo/policies/fig5.json" "$work/policies/fig5.json"
# New horizons are drawn from 1..2H (H = 256 for fig5), where weights take real work.
export HORIZON_SPAN=512

# start_pair CACHE_ENTRIES: starts fechner and the peer, each with a weight cache of
# CACHE_ENTRIES (0: off, so that every new-horizon request computes its weights), and
# sets fport and pport.
start_pair() {
  local entries="$1"
  fport="$(free_port)"
  NO_COLOR=1 RUST_LOG=warn "$bin" serve --addr "127.0.0.1:$fport" --policies "$work/policies" \
    --weight-cache-entries "$entries" >"$work/fechner-$entries.log" 2>&1 &
  pids+=($!)
  pport="$(free_port)"
  (cd "$here/peer" && PEER_LIBRARY="$repo/policies/fig5.json" PEER_LIBRARY_ID=fig5 PEER_WEIGHT_CACHE="$entries" \
    exec "$venv/bin/uvicorn" app:app --host 127.0.0.1 --port "$pport" --workers "$workers" \
    --log-level warning --no-access-log) >"$work/peer-$entries.log" 2>&1 &
  pids+=($!)
  wait_ready "http://127.0.0.1:$fport/readyz"
  wait_ready "http://127.0.0.1:$pport/healthz"
}

# stop_pair: stops the servers start_pair started.
stop_pair() {
  stop_pids "${pids[@]}"
  pids=()
}

start_pair 4096
body='{"state": "0,0", "discount": {"kind": "horizon", "steps": 20}}'
echo "fechner: $(curl -sS --json "$body" "http://127.0.0.1:$fport/v1/libraries/fig5/decide")" >&2
echo "peer:    $(curl -sS --json "$body" "http://127.0.0.1:$pport/v1/libraries/fig5/decide")" >&2

run() {
  local name="$1" port="$2" script="$3"
  echo "wrk: $name $script (${THREADS} threads, ${CONNECTIONS} connections, ${DURATION} s)" >&2
  timeout "$((DURATION + 30))" wrk --threads "$THREADS" --connections "$CONNECTIONS" \
    --duration "${DURATION}s" --timeout 5s --latency --script "$here/$script" \
    "http://127.0.0.1:$port" >"$work/$name-$script.txt"
}
rps() { awk '/^Requests\/sec:/ { print $2 }' "$work/$1.txt"; }
p99() { awk '/Latency Distribution/ { on = 1; next } on && $1 == "99%" { print $2; exit }' "$work/$1.txt"; }
errors() {
  awk '/Non-2xx or 3xx responses:/ { n += $NF }
       /Socket errors:/ { for (i = 3; i <= NF; i++) { gsub(/,/, "", $i); if ($i ~ /^[0-9]+$/) n += $i } }
       END { print n + 0 }' "$work/$1.txt"
}

load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
run fechner "$fport" decide.lua
run peer "$pport" decide.lua
stop_pair
start_pair 0
run fechner "$fport" decide-new-horizon.lua
run peer "$pport" decide-new-horizon.lua

echo
echo "decide on fig5, loopback, wrk ${THREADS} threads, ${CONNECTIONS} connections, ${DURATION} s; peer: uvicorn, ${workers} workers; $(nproc) cores; load average before: ${load_before}, after: $(cut -d' ' -f1-3 /proc/loadavg)"
echo
echo "| load | fechner req/s | peer req/s | fechner ÷ peer | fechner p99 | peer p99 | errors (fechner, peer) |"
echo "|---|---:|---:|---:|---:|---:|---|"
for script in decide.lua decide-new-horizon.lua; do
  f="$(rps "fechner-$script")"
  p="$(rps "peer-$script")"
  printf '| %s | %.0f | %.0f | %s | %s | %s | %s, %s |\n' "${script%.lua}" "$f" "$p" \
    "$(awk -v a="$f" -v b="$p" 'BEGIN { if (b + 0 == 0) print "n/a"; else printf "%.1f", a / b }')" \
    "$(p99 "fechner-$script")" "$(p99 "peer-$script")" "$(errors "fechner-$script")" "$(errors "peer-$script")"
done
