#!/usr/bin/env bash
# Load test of fechner serve on loopback, with wrk: GET /healthz (the floor), POST decide
# with one cached spec, and POST decide with a new horizon on every request. Prints a
# markdown table of requests/s, p50 and p99 latency, and their ratios to /healthz.
#
# Usage: bench/load.sh            (from anywhere in the repository)
# Environment: THREADS (2), CONNECTIONS (64), DURATION (seconds, 10), FECHNER_LIBRARY (fig5),
#              CARGO_TARGET_DIR (target).
set -euo pipefail

THREADS="${THREADS:-2}"
CONNECTIONS="${CONNECTIONS:-64}"
DURATION="${DURATION:-10}"
export FECHNER_LIBRARY="${FECHNER_LIBRARY:-fig5}"

for n in "$THREADS" "$CONNECTIONS" "$DURATION"; do
  [[ "$n" =~ ^[1-9][0-9]*$ ]] || { echo "THREADS, CONNECTIONS and DURATION must be positive integers" >&2; exit 2; }
done

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"

if ! command -v wrk >/dev/null 2>&1; then
  echo "installing wrk (Debian package wrk)" >&2
  sudo=""
  [[ "$(id -u)" == 0 ]] || sudo="sudo"
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends wrk >/dev/null
fi
command -v curl >/dev/null 2>&1 || { echo "curl is needed" >&2; exit 2; }

echo "building the release binary" >&2
(cd "$repo" && cargo build --release --quiet)
target_dir="${CARGO_TARGET_DIR:-$repo/target}"
[[ "$target_dir" = /* ]] || target_dir="$repo/$target_dir"
bin="$target_dir/release/fechner"

work="$(mktemp -d)"
server_pid=""
cleanup() {
  if [[ -n "$server_pid" ]] && kill -0 "$server_pid" 2>/dev/null; then
    kill "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# A policies directory that does not exist: the server serves its built-in library. Port 0:
# the kernel picks a free port, which the server prints.
NO_COLOR=1 RUST_LOG="${RUST_LOG:-warn,fechner=info}" \
  "$bin" serve --addr 127.0.0.1:0 --policies "$work/no-policies" >"$work/server.log" 2>&1 &
server_pid=$!

addr=""
for _ in $(seq 1 300); do
  addr="$(sed -n 's/.*listening on[^0-9]*\(127\.0\.0\.1:[0-9][0-9]*\).*/\1/p' "$work/server.log" | head -n 1)"
  [[ -n "$addr" ]] && break
  kill -0 "$server_pid" 2>/dev/null || { echo "the server exited:" >&2; cat "$work/server.log" >&2; exit 1; }
  sleep 0.1
done
[[ -n "$addr" ]] || { echo "the server printed no address within 30 s:" >&2; cat "$work/server.log" >&2; exit 1; }
base="http://$addr"

for _ in $(seq 1 300); do
  [[ "$(curl -s -o /dev/null -w '%{http_code}' "$base/readyz")" == 200 ]] && break
  sleep 0.1
done
decide_body='{"state": "0,0", "discount": {"kind": "horizon", "steps": 20}}'
for check in "$base/healthz" "$base/readyz"; do
  curl -sS --fail-with-body -o /dev/null "$check"
done
curl -sS --fail-with-body -o /dev/null --json "$decide_body" "$base/v1/libraries/$FECHNER_LIBRARY/decide"

# run NAME [wrk args…]: runs wrk, keeps its output in $work/NAME.txt.
run() {
  local name="$1"
  shift
  echo "wrk: $name (${THREADS} threads, ${CONNECTIONS} connections, ${DURATION} s)" >&2
  timeout "$((DURATION + 30))" wrk --threads "$THREADS" --connections "$CONNECTIONS" \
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

run healthz "$base/healthz"
run decide --script "$here/decide.lua" "$base"
run decide-new-horizon --script "$here/decide-new-horizon.lua" "$base"

for name in healthz decide decide-new-horizon; do
  if [[ -z "$(field "$name" rps)" ]]; then
    echo "could not read wrk's output for $name:" >&2
    cat "$work/$name.txt" >&2
    exit 1
  fi
done

base_rps="$(field healthz rps)"
base_p99="$(field healthz p99)"
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { if (b + 0 == 0 || a == "nan" || b == "nan") print "n/a"; else printf "%.2f", a / b }'; }

echo
echo "fechner serve, loopback, wrk ${THREADS} threads, ${CONNECTIONS} connections, ${DURATION} s, library ${FECHNER_LIBRARY}"
echo
echo "| endpoint | requests/s | p50 (ms) | p99 (ms) | req/s ÷ /healthz | p99 ÷ /healthz p99 | errors |"
echo "|---|---:|---:|---:|---:|---:|---:|"
status=0
for name in healthz decide decide-new-horizon; do
  case "$name" in
    healthz) label="GET /healthz" ;;
    decide) label="POST decide (one spec)" ;;
    decide-new-horizon) label="POST decide (new horizon each request)" ;;
  esac
  rps="$(field "$name" rps)"
  p99="$(field "$name" p99)"
  errors="$(field "$name" errors)"
  [[ "$errors" == 0 ]] || status=1
  printf '| %s | %.0f | %s | %s | %s | %s | %s |\n' "$label" "$rps" "$(field "$name" p50)" "$p99" \
    "$(ratio "$rps" "$base_rps")" "$(ratio "$p99" "$base_p99")" "$errors"
done
if [[ "$status" != 0 ]]; then
  echo >&2
  echo "some requests failed (non-2xx responses or socket errors); wrk's output is above in the table's errors column" >&2
fi
exit "$status"
