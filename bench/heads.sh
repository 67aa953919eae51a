#!/usr/bin/env bash
# Load test of value heads and model libraries on loopback, with wrk, in one run against one
# server, as ratios to the tabular decide measured in the same run: POST decide on fig5 (the
# reference), POST decide on a model library (the MLP of tests/data/models, observation
# 8 -> 64 -> 64 -> 4x32), POST decide/batch with 256 observations (observations/s), and
# POST /v1/weights for a grid already seen (64 factors). Then the latency of /v1/weights for
# NEW_GRIDS grids of 64 factors never seen before (each a new factorisation), by curl.
# Prints a markdown table with the targets.
#
# Usage: bench/heads.sh            (from anywhere in the repository)
# Environment: THREADS (2), CONNECTIONS (64), DURATION (seconds, 10), MODEL_BATCH (256),
#              BATCH_CONNECTIONS (8), NEW_GRIDS (20), CARGO_TARGET_DIR (target), SKIP_BUILD.
set -euo pipefail

THREADS="${THREADS:-2}"
CONNECTIONS="${CONNECTIONS:-64}"
DURATION="${DURATION:-10}"
BATCH_CONNECTIONS="${BATCH_CONNECTIONS:-8}"
NEW_GRIDS="${NEW_GRIDS:-20}"
export MODEL_BATCH="${MODEL_BATCH:-256}"
export MODEL_LIBRARY=mlp FECHNER_LIBRARY=fig5 DECIDE_STATE="0,0"

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"

# shellcheck source=bench/common.sh
source "$here/common.sh"
need_wrk
command -v curl >/dev/null 2>&1 || { echo "curl is needed" >&2; exit 2; }
command -v python3 >/dev/null 2>&1 || { echo "python3 is needed" >&2; exit 2; }

release_binary

work="$(mktemp -d)"
server_pid=""
cleanup() {
  [[ -z "$server_pid" ]] || stop_pids "$server_pid"
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# One library directory: fig5 and the MLP model library.
mkdir -p "$work/policies"
cp "$repo/policies/fig5.json" "$repo/tests/data/models/mlp.json" "$repo/tests/data/models/mlp.onnx" "$work/policies/"
log="$work/server.log"
NO_COLOR=1 RUST_LOG="${RUST_LOG:-warn,fechner=info}" "$bin" serve --addr 127.0.0.1:0 --policies "$work/policies" >"$log" 2>&1 &
server_pid=$!
addr=""
for _ in $(seq 1 600); do
  addr="$(sed -n 's/.*listening on[^0-9]*\(127\.0\.0\.1:[0-9][0-9]*\).*/\1/p' "$log" | head -n 1)"
  [[ -n "$addr" ]] && break
  kill -0 "$server_pid" 2>/dev/null || { cat "$log" >&2; exit 1; }
  sleep 0.1
done
[[ -n "$addr" ]] || { echo "no address" >&2; cat "$log" >&2; exit 1; }
base="http://$addr"
wait_ready "$base/readyz"

# Each request once, so that a bad body fails here rather than as wrk's errors.
obs='[0.1, -0.2, 0.3, 0.05, -0.4, 0.25, 0.0, 0.6]'
curl -sS --fail-with-body -o /dev/null --json '{"state": "0,0", "discount": {"kind": "horizon", "steps": 20}}' "$base/v1/libraries/fig5/decide"
curl -sS --fail-with-body -o /dev/null --json "{\"observation\": $obs, \"discount\": {\"kind\": \"horizon\", \"steps\": 20}}" "$base/v1/libraries/mlp/decide"

run() {
  local name="$1" conns="$2"
  shift 2
  echo "wrk: $name (${THREADS} threads, ${conns} connections, ${DURATION} s)" >&2
  timeout "$((DURATION + 30))" wrk --threads "$THREADS" --connections "$conns" \
    --duration "${DURATION}s" --timeout 5s --latency "$@" >"$work/$name.txt"
}
rps() { awk '/^Requests\/sec:/ { print $2 }' "$work/$1.txt"; }
errors() {
  awk '/Non-2xx or 3xx responses:/ { n += $NF }
       /Socket errors:/ { for (i = 3; i <= NF; i++) { gsub(/,/, "", $i); if ($i ~ /^[0-9]+$/) n += $i } }
       END { print n + 0 }' "$work/$1.txt"
}

load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
run decide "$CONNECTIONS" --script "$here/decide.lua" "$base"
run model-decide "$CONNECTIONS" --script "$here/model-decide.lua" "$base"
run model-batch "$BATCH_CONNECTIONS" --script "$here/model-batch.lua" "$base"
run weights "$CONNECTIONS" --script "$here/weights.lua" "$base"

# New grids: each request a grid of 64 factors never seen (the default grid, scaled by a
# factor that differs per request), so that each pays for its factorisation and max_k.
python3 - "$base" "$NEW_GRIDS" >"$work/new-grids.txt" <<'PY'
import json, math, sys, time, urllib.request
base, n = sys.argv[1], int(sys.argv[2])
m, h = 64, 1024
times = []
for i in range(n):
    s = [math.exp(math.log(4.0) + (math.log(1 / (4 * h)) - math.log(4.0)) * j / (m - 1)) for j in range(m)]
    scale = 1.0 + 1e-3 * (i + 1)
    g = sorted(math.exp(-x * scale) for x in s)
    body = json.dumps({"gammas": g, "discount": {"kind": "horizon", "steps": 20}, "precision": 1e-6}).encode()
    req = urllib.request.Request(base + "/v1/weights", body, {"content-type": "application/json"})
    t0 = time.perf_counter()
    with urllib.request.urlopen(req) as r:
        r.read()
    times.append(time.perf_counter() - t0)
times.sort()
print(f"{1000 * times[len(times) // 2]:.2f} {1000 * times[-1]:.2f}")
PY
read -r new_p50 new_max <"$work/new-grids.txt"

base_rps="$(rps decide)"
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { if (b + 0 == 0) print "n/a"; else printf "%.2f", a / b }'; }
meets() { awk -v a="$1" -v op="$2" -v b="$3" 'BEGIN { if (op == ">=" ? a + 0 >= b + 0 : a + 0 < b + 0) print "yes"; else print "no" }'; }
obs_rate="$(awk -v r="$(rps model-batch)" -v n="$MODEL_BATCH" 'BEGIN { printf "%.0f", r * n }')"
status=0
echo
echo "fechner serve, loopback, wrk ${THREADS} threads, ${CONNECTIONS} connections (batch: ${BATCH_CONNECTIONS}), ${DURATION} s, $(nproc) cores, load average before: ${load_before}"
echo
echo "| request | requests/s | ÷ tabular decide | target | met | errors |"
echo "|---|---:|---:|---|---|---:|"
for name in decide model-decide model-batch weights; do
  r="$(rps "$name")"
  e="$(errors "$name")"
  [[ "$e" == 0 ]] || status=1
  q="$(ratio "$r" "$base_rps")"
  case "$name" in
    decide) label="POST decide, fig5 (tabular)"; target="(reference)"; met="" ;;
    model-decide) label="POST decide, model library (MLP 8-64-64-4x32)"; target="≥ 0.5×"; met="$(meets "$q" ">=" 0.5)" ;;
    model-batch) label="POST decide/batch, ${MODEL_BATCH} observations (${obs_rate} observations/s)"; target="≥ 100 000 observations/s"; met="$(meets "$obs_rate" ">=" 100000)" ;;
    weights) label="POST /v1/weights, grid of 64 already seen"; target="≥ 0.5×"; met="$(meets "$q" ">=" 0.5)" ;;
  esac
  printf '| %s | %.0f | %s | %s | %s | %s |\n' "$label" "$r" "$q" "$target" "$met" "$e"
done
echo "| POST /v1/weights, new grid of 64 (${NEW_GRIDS} grids) | p50 ${new_p50} ms, max ${new_max} ms | | < 20 ms | $(meets "$new_p50" "<" 20) | |"
echo
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
exit "$status"
