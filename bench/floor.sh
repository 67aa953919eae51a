#!/usr/bin/env bash
# The HTTP floor: fechner serve beside bench/anchor, the service a user could write by hand
# on the same stack (tokio, axum 0.8, serde_json, no middleware): GET /healthz in plain text
# and POST /decide summing 5 rows of 256 numbers. Both are built in release and started on
# free loopback ports; wrk (1 thread, 64 connections, 5 s) loads /healthz and decide of each
# in turn, ROUNDS times, the order reversed every other round. fechner runs twice: with the
# default logging (the per-request line on, to a file, as a deployment writes it) and with
# RUST_LOG=info,fechner::request=warn (the per-request line off). Prints a markdown table of
# requests/s and the ratios fechner ÷ anchor per round, their min–max, and the load average
# before and after; then the CPU time each server spent per request (user + system, from
# /proc), which other load on the machine disturbs less than requests/s, and its ratio
# anchor ÷ fechner (1 = as lean as the anchor).
#
# Usage: bench/floor.sh            (from anywhere in the repository)
# Environment: ROUNDS (4), DURATION (seconds, 5), CONNECTIONS (64), FECHNER_LIBRARY (fig5),
#              DECIDE_STATE ("0,0"), CARGO_TARGET_DIR (target; the anchor builds in its
#              anchor/ folder), SKIP_BUILD (unset), KEEP_LOGS (a directory to copy the
#              servers' logs to).
set -euo pipefail

ROUNDS="${ROUNDS:-4}"
DURATION="${DURATION:-5}"
CONNECTIONS="${CONNECTIONS:-64}"
FECHNER_LIBRARY="${FECHNER_LIBRARY:-fig5}"
DECIDE_STATE="${DECIDE_STATE:-0,0}"
for n in "$ROUNDS" "$DURATION" "$CONNECTIONS"; do
  [[ "$n" =~ ^[1-9][0-9]*$ ]] || { echo "ROUNDS, DURATION and CONNECTIONS must be positive integers" >&2; exit 2; }
done

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"
for tool in wrk curl python3; do
  command -v "$tool" >/dev/null 2>&1 || { echo "$tool is needed (bench/load.sh installs wrk)" >&2; exit 2; }
done

# shellcheck source=bench/common.sh
source "$here/common.sh"
release_binary
anchor_binary

work="$(mktemp -d)"
pids=()
cleanup() {
  stop_pids "${pids[@]}"
  if [[ -n "${KEEP_LOGS:-}" ]]; then
    mkdir -p "$KEEP_LOGS" && cp "$work"/*.log "$KEEP_LOGS"/ 2>/dev/null || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# start_fechner NAME [env assignments…]: fechner serve (built-in library) on a free port,
# its log in $work/NAME.log; sets base_NAME.
start_fechner() {
  local name="$1" log="$work/$1.log" addr="" pid
  shift
  env "$@" NO_COLOR=1 "$bin" serve --addr 127.0.0.1:0 --policies "$work/no-policies" >"$log" 2>&1 &
  pid=$!
  pids+=("$pid")
  printf -v "pid_$name" '%s' "$pid"
  for _ in $(seq 1 300); do
    addr="$(sed -n 's/.*listening on[^0-9]*\(127\.0\.0\.1:[0-9][0-9]*\).*/\1/p' "$log" | head -n 1)"
    [[ -n "$addr" ]] && break
    kill -0 "$pid" 2>/dev/null || { echo "fechner exited:" >&2; cat "$log" >&2; exit 1; }
    sleep 0.1
  done
  [[ -n "$addr" ]] || { echo "fechner printed no address within 30 s" >&2; exit 1; }
  wait_ready "http://$addr/readyz"
  printf -v "base_$name" '%s' "http://$addr"
}

port="$(free_port)"
"$anchor_bin" "127.0.0.1:$port" >"$work/anchor.log" 2>&1 &
pids+=("$!")
pid_anchor="$!"
base_anchor="http://127.0.0.1:$port"
wait_ready "$base_anchor/healthz"
# The default logging: RUST_LOG unset (info), every request's line written to the log file.
start_fechner fechner -u RUST_LOG
start_fechner quiet RUST_LOG=info,fechner::request=warn

fechner_path="/v1/libraries/$FECHNER_LIBRARY/decide"
fechner_body="{\"state\": \"$DECIDE_STATE\", \"discount\": {\"kind\": \"horizon\", \"steps\": 20}}"
anchor_path="/decide"
anchor_body='{"state": 0, "discount": {"kind": "horizon", "steps": 20}}'
for b in "$base_fechner" "$base_quiet"; do
  curl -sS --fail-with-body -o /dev/null --json "$fechner_body" "$b$fechner_path"
done
curl -sS --fail-with-body -o /dev/null --json "$anchor_body" "$base_anchor$anchor_path"

# cpu_ticks PID: user + system clock ticks the process has used.
cpu_ticks() { awk '{ print $14 + $15 }' "/proc/$1/stat"; }

# load OUT PID URL [PATH BODY]: wrk on URL (a POST of BODY to PATH when given); prints
# req/s and the server PID's CPU microseconds per request.
load() {
  local out="$1" pid="$2" url="$3" before after
  before="$(cpu_ticks "$pid")"
  if [[ $# -gt 3 ]]; then
    WRK_PATH="$4" WRK_BODY="$5" timeout "$((DURATION + 30))" wrk -t1 -c"$CONNECTIONS" -d"${DURATION}s" \
      --timeout 5s --script "$here/post.lua" "$url" >"$work/$out.txt"
  else
    timeout "$((DURATION + 30))" wrk -t1 -c"$CONNECTIONS" -d"${DURATION}s" --timeout 5s "$url" >"$work/$out.txt"
  fi
  after="$(cpu_ticks "$pid")"
  if grep -q 'Non-2xx\|Socket errors' "$work/$out.txt"; then
    echo "errors in $out:" >&2
    cat "$work/$out.txt" >&2
    exit 1
  fi
  awk -v t="$((after - before))" -v hz="$(getconf CLK_TCK)" '
    /requests in/ { n = $1 }
    /^Requests\/sec:/ { rps = $2 }
    END { printf "%s %.2f\n", rps, (n > 0 ? t / hz * 1e6 / n : 0) }' "$work/$out.txt"
}

ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", a / b }'; }

load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
rows=()
cpu_rows=()
for round in $(seq 1 "$ROUNDS"); do
  order=(anchor fechner quiet)
  ((round % 2 == 0)) && order=(quiet fechner anchor)
  declare -A h=() d=() hc=() dc=()
  for server in "${order[@]}"; do
    base_var="base_$server" pid_var="pid_$server"
    echo "round $round: $server /healthz" >&2
    read -r h[$server] hc[$server] < <(load "$server-h-$round" "${!pid_var}" "${!base_var}/healthz")
  done
  for server in "${order[@]}"; do
    base_var="base_$server" pid_var="pid_$server"
    echo "round $round: $server decide" >&2
    if [[ "$server" == anchor ]]; then
      read -r d[$server] dc[$server] < <(load "$server-d-$round" "${!pid_var}" "${!base_var}" "$anchor_path" "$anchor_body")
    else
      read -r d[$server] dc[$server] < <(load "$server-d-$round" "${!pid_var}" "${!base_var}" "$fechner_path" "$fechner_body")
    fi
  done
  rows+=("$round ${h[anchor]} ${h[fechner]} ${h[quiet]} ${d[anchor]} ${d[fechner]} ${d[quiet]}")
  cpu_rows+=("$round ${hc[anchor]} ${hc[fechner]} ${hc[quiet]} ${dc[anchor]} ${dc[fechner]} ${dc[quiet]}")
done
load_after="$(cut -d' ' -f1-3 /proc/loadavg)"

echo
echo "fechner serve (library $FECHNER_LIBRARY) beside bench/anchor, loopback, wrk 1 thread, $CONNECTIONS connections, $DURATION s a run, $ROUNDS rounds, $(nproc) cores; load average before: $load_before, after: $load_after"
echo
echo "| round | anchor /healthz | fechner /healthz | ÷ anchor | log off | ÷ anchor | anchor decide | fechner decide | ÷ anchor | log off | ÷ anchor |"
echo "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
for row in "${rows[@]}"; do
  read -r r ha hf hq da df dq <<<"$row"
  printf '| %s | %.0f | %.0f | %s | %.0f | %s | %.0f | %.0f | %s | %.0f | %s |\n' \
    "$r" "$ha" "$hf" "$(ratio "$hf" "$ha")" "$hq" "$(ratio "$hq" "$ha")" \
    "$da" "$df" "$(ratio "$df" "$da")" "$dq" "$(ratio "$dq" "$da")"
done
printf '%s\n' "${rows[@]}" | awk '
  function upd(i, v) { if (!(i in lo) || v < lo[i]) lo[i] = v; if (!(i in hi) || v > hi[i]) hi[i] = v }
  { upd(1, $3 / $2); upd(2, $4 / $2); upd(3, $6 / $5); upd(4, $7 / $5) }
  END {
    printf "| min–max | | | %.2f–%.2f | | %.2f–%.2f | | | %.2f–%.2f | | %.2f–%.2f |\n", lo[1], hi[1], lo[2], hi[2], lo[3], hi[3], lo[4], hi[4]
  }'

echo
echo "CPU time per request (µs, user + system of the server process), and anchor ÷ fechner:"
echo
echo "| round | anchor /healthz | fechner /healthz | anchor ÷ | log off | anchor ÷ | anchor decide | fechner decide | anchor ÷ | log off | anchor ÷ |"
echo "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
for row in "${cpu_rows[@]}"; do
  read -r r ha hf hq da df dq <<<"$row"
  printf '| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |\n' \
    "$r" "$ha" "$hf" "$(ratio "$ha" "$hf")" "$hq" "$(ratio "$ha" "$hq")" \
    "$da" "$df" "$(ratio "$da" "$df")" "$dq" "$(ratio "$da" "$dq")"
done
printf '%s\n' "${cpu_rows[@]}" | awk '
  function upd(i, v) { if (!(i in lo) || v < lo[i]) lo[i] = v; if (!(i in hi) || v > hi[i]) hi[i] = v }
  { upd(1, $2 / $3); upd(2, $2 / $4); upd(3, $5 / $6); upd(4, $5 / $7) }
  END {
    printf "| min–max | | | %.2f–%.2f | | %.2f–%.2f | | | %.2f–%.2f | | %.2f–%.2f |\n", lo[1], hi[1], lo[2], hi[2], lo[3], hi[3], lo[4], hi[4]
  }'
