#!/usr/bin/env bash
# Load test of fechner serve on loopback, with wrk, in one run: GET /healthz (the floor),
# POST decide with one cached spec, POST decide with a new horizon on every request (a
# second server with its weight cache off, so that every request computes its weights),
# episode steps (EPISODE_COUNT episodes created with curl, stepped round-robin), and
# decide/batch (BATCH_ITEMS items a request, BATCH_CONNECTIONS connections). Prints a
# markdown table of requests/s, p50 and p99 latency, their ratios to /healthz, and the
# batch's policy evaluations per second (items/s × policies), with the targets.
#
# Usage: bench/load.sh            (from anywhere in the repository)
# Environment: THREADS (2), CONNECTIONS (64), DURATION (seconds, 10), FECHNER_LIBRARY (fig5),
#              FECHNER_POLICIES (a policies directory to serve; default: the built-in
#              library), EPISODE_COUNT (256), BATCH_ITEMS (1000), BATCH_CONNECTIONS (8),
#              DECIDE_STATE ("0,0"), CARGO_TARGET_DIR (target), SKIP_BUILD (unset).
set -euo pipefail

THREADS="${THREADS:-2}"
CONNECTIONS="${CONNECTIONS:-64}"
DURATION="${DURATION:-10}"
EPISODE_COUNT="${EPISODE_COUNT:-256}"
BATCH_CONNECTIONS="${BATCH_CONNECTIONS:-8}"
export FECHNER_LIBRARY="${FECHNER_LIBRARY:-fig5}"
export BATCH_ITEMS="${BATCH_ITEMS:-1000}"
export DECIDE_STATE="${DECIDE_STATE:-0,0}"
export WRK_THREADS="$THREADS"

for n in "$THREADS" "$CONNECTIONS" "$DURATION" "$EPISODE_COUNT" "$BATCH_ITEMS" "$BATCH_CONNECTIONS"; do
  [[ "$n" =~ ^[1-9][0-9]*$ ]] || { echo "THREADS, CONNECTIONS, DURATION, EPISODE_COUNT, BATCH_ITEMS and BATCH_CONNECTIONS must be positive integers" >&2; exit 2; }
done

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"

# shellcheck source=bench/common.sh
source "$here/common.sh"
need_wrk
command -v curl >/dev/null 2>&1 || { echo "curl is needed" >&2; exit 2; }
command -v python3 >/dev/null 2>&1 || { echo "python3 is needed (to read JSON answers)" >&2; exit 2; }

release_binary

work="$(mktemp -d)"
server_pids=()
cleanup() {
  stop_pids "${server_pids[@]}"
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# start_server NAME [serve options…]: starts `fechner serve` on a free port (port 0: the
# kernel picks one, which the server prints), waits until it is ready, and sets
# base_NAME to its URL. Without FECHNER_POLICIES, a policies directory that does not
# exist: the server serves its built-in library.
start_server() {
  local name="$1" log="$work/server-$1.log" addr="" pid
  shift
  NO_COLOR=1 RUST_LOG="${RUST_LOG:-warn,fechner=info}" \
    "$bin" serve --addr 127.0.0.1:0 --policies "${FECHNER_POLICIES:-$work/no-policies}" "$@" >"$log" 2>&1 &
  pid=$!
  server_pids+=("$pid")
  for _ in $(seq 1 300); do
    addr="$(sed -n 's/.*listening on[^0-9]*\(127\.0\.0\.1:[0-9][0-9]*\).*/\1/p' "$log" | head -n 1)"
    [[ -n "$addr" ]] && break
    kill -0 "$pid" 2>/dev/null || { echo "the server exited:" >&2; cat "$log" >&2; exit 1; }
    sleep 0.1
  done
  [[ -n "$addr" ]] || { echo "the server printed no address within 30 s:" >&2; cat "$log" >&2; exit 1; }
  wait_ready "http://$addr/readyz"
  printf -v "base_$name" '%s' "http://$addr"
}

start_server main
base="$base_main"
decide_body="{\"state\": \"$DECIDE_STATE\", \"discount\": {\"kind\": \"horizon\", \"steps\": 20}}"
for check in "$base/healthz" "$base/readyz"; do
  curl -sS --fail-with-body -o /dev/null "$check"
done
curl -sS --fail-with-body -o /dev/null --json "$decide_body" "$base/v1/libraries/$FECHNER_LIBRARY/decide"

# The library's size: policies per batch item, and the states the batch cycles over.
curl -sS --fail-with-body -o "$work/summary.json" "$base/v1/libraries/$FECHNER_LIBRARY"
read -r n_policies n_states horizon < <(python3 -c 'import json, sys; d = json.load(open(sys.argv[1])); print(len(d["policies"]), d["states"], d["horizon"])' "$work/summary.json")
export BATCH_STATES="$n_states"
# New horizons are drawn from 1..2H: beyond about 2H every weight over τ = 1..H is 1 to
# within e^-42 and costs next to nothing, so a run there would not pay for new weights.
export HORIZON_SPAN="$((2 * horizon))"

# Episodes to step: a horizon far beyond the steps a run takes, so that every step is a
# real decision on a new (shifted) spec, whose weights each episode after the first finds
# cached.
export EPISODES="$work/episodes.txt"
episode_body="{\"state\": \"$DECIDE_STATE\", \"discount\": {\"kind\": \"horizon\", \"steps\": 100000000}}"
for _ in $(seq 1 "$EPISODE_COUNT"); do
  curl -sS --fail-with-body --json "$episode_body" "$base/v1/libraries/$FECHNER_LIBRARY/episodes"
  echo
done | python3 -c 'import json, sys; [print(json.loads(l)["episode"]) for l in sys.stdin if l.strip()]' >"$EPISODES"

# run NAME CONNECTIONS [wrk args…]: runs wrk, keeps its output in $work/NAME.txt.
run() {
  local name="$1" conns="$2"
  shift 2
  echo "wrk: $name (${THREADS} threads, ${conns} connections, ${DURATION} s)" >&2
  timeout "$((DURATION + 30))" wrk --threads "$THREADS" --connections "$conns" \
    --duration "${DURATION}s" --timeout 5s --latency "$@" >"$work/$name.txt"
}

# A duration as wrk prints it (850.00us, 1.23ms, 2.00s, 1.50m) in milliseconds.
to_ms() {
  awk -v t="$1" 'BEGIN {
    if (match(t, /^[0-9.]+/) == 0) { print "nan"; exit }
    v = substr(t, 1, RLENGTH); u = substr(t, RLENGTH + 1)
    f = (u == "us") ? 0.001 : (u == "ms") ? 1 : (u == "s") ? 1000 : (u == "m") ? 60000 : (u == "h") ? 3600000 : -1
    if (f < 0) { print "nan"; exit }
    printf "%.3f\n", v * f
  }'
}

# field NAME WHAT: Requests/sec, the 50%/99% latencies in ms, or the error count.
field() {
  local out="$work/$1.txt"
  case "$2" in
    rps) awk '/^Requests\/sec:/ { print $2 }' "$out" ;;
    p50 | p99)
      local pct="${2#p}%"
      to_ms "$(awk -v p="$pct" '/Latency Distribution/ { on = 1; next } on && $1 == p { print $2; exit }' "$out")"
      ;;
    errors)
      awk '/Non-2xx or 3xx responses:/ { n += $NF }
           /Socket errors:/ { for (i = 3; i <= NF; i++) { gsub(/,/, "", $i); if ($i ~ /^[0-9]+$/) n += $i } }
           END { print n + 0 }' "$out"
      ;;
  esac
}

load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
names=(healthz decide decide-new-horizon episode-step batch)
run healthz "$CONNECTIONS" "$base/healthz"
run decide "$CONNECTIONS" --script "$here/decide.lua" "$base"
# New horizons on a second server whose weight cache is off: every request computes its
# weights (the miss count from its /metrics is checked against the requests wrk sent).
start_server nocache --weight-cache-entries 0
run decide-new-horizon "$CONNECTIONS" --script "$here/decide-new-horizon.lua" "$base_nocache"
nocache_misses="$(curl -sS --fail-with-body "$base_nocache/metrics" | awk '$1 == "fechner_weight_cache_misses_total" { print $2 }')"
nocache_requests="$(awk '/requests in/ { print $1; exit }' "$work/decide-new-horizon.txt")"
stop_pids "${server_pids[1]}"
run episode-step "$CONNECTIONS" --script "$here/episode-step.lua" "$base"
run batch "$BATCH_CONNECTIONS" --script "$here/decide-batch.lua" "$base"

for name in "${names[@]}"; do
  if [[ -z "$(field "$name" rps)" ]]; then
    echo "could not read wrk's output for $name:" >&2
    cat "$work/$name.txt" >&2
    exit 1
  fi
done

base_rps="$(field healthz rps)"
base_p99="$(field healthz p99)"
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { if (b + 0 == 0 || a == "nan" || b == "nan") print "n/a"; else printf "%.2f", a / b }'; }
# meets VALUE OP LIMIT: "yes" or "no".
meets() { awk -v a="$1" -v op="$2" -v b="$3" 'BEGIN { if (a == "n/a" || a == "nan") print "n/a"; else if (op == ">=" ? a + 0 >= b + 0 : a + 0 < b + 0) print "yes"; else print "no" }'; }

echo
echo "fechner serve, loopback, wrk ${THREADS} threads, ${CONNECTIONS} connections (batch: ${BATCH_CONNECTIONS}), ${DURATION} s, library ${FECHNER_LIBRARY} (${n_policies} policies, ${n_states} states), $(nproc) cores, load average before: ${load_before}"
echo
echo "| endpoint | requests/s | p50 (ms) | p99 (ms) | req/s ÷ /healthz | p99 ÷ /healthz p99 | target | met | errors |"
echo "|---|---:|---:|---:|---:|---:|---|---|---:|"
status=0
for name in "${names[@]}"; do
  rps="$(field "$name" rps)"
  p99="$(field "$name" p99)"
  errors="$(field "$name" errors)"
  r="$(ratio "$rps" "$base_rps")"
  case "$name" in
    healthz) label="GET /healthz"; target="(floor)"; met="" ;;
    decide) label="POST decide (one spec)"; target="≥ 0.7× /healthz"; met="$(meets "$r" ">=" 0.7)" ;;
    decide-new-horizon) label="POST decide (new horizon each request)"; target="≥ 0.5×"; met="$(meets "$r" ">=" 0.5)" ;;
    episode-step) label="POST episode step (${EPISODE_COUNT} episodes)"; target="≥ 0.5×"; met="$(meets "$r" ">=" 0.5)" ;;
    batch)
      evals="$(awk -v r="$rps" -v i="$BATCH_ITEMS" -v p="$n_policies" 'BEGIN { printf "%.0f", r * i * p }')"
      label="POST decide/batch (${BATCH_ITEMS} items; $(awk -v r="$rps" -v i="$BATCH_ITEMS" 'BEGIN { printf "%.0f", r * i }') items/s, ${evals} evaluations/s)"
      target="≥ 5e6 evaluations/s"; met="$(meets "$evals" ">=" 5000000)" ;;
  esac
  [[ "$errors" == 0 ]] || status=1
  printf '| %s | %.0f | %s | %s | %s | %s | %s | %s | %s |\n' "$label" "$rps" "$(field "$name" p50)" "$p99" \
    "$r" "$(ratio "$p99" "$base_p99")" "$target" "$met" "$errors"
done
echo
decide_p99="$(field decide p99)"
echo "p99 of decide at ${CONNECTIONS} connections: ${decide_p99} ms (target < 2 ms: $(meets "$decide_p99" "<" 2)); /healthz's own p99 is ${base_p99} ms, so host jitter alone is $(meets "$base_p99" "<" 2 | sed 's/yes/within/;s/no/above/') the target; ratio $(ratio "$decide_p99" "$base_p99")"
echo "new horizons: ${nocache_misses:-?} weight vectors computed for ${nocache_requests:-?} requests (the cache was off), steps 1..${HORIZON_SPAN}"
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
if [[ "$status" != 0 ]]; then
  echo >&2
  echo "some requests failed (non-2xx responses or socket errors); wrk's output is above in the table's errors column" >&2
fi
exit "$status"
