#!/usr/bin/env bash
# The HTTP floor in instructions: fechner serve and bench/anchor each run under
# valgrind --tool=callgrind, which counts the instructions the server executes whatever
# else the machine is doing (a shared machine moves requests/s by a factor of two; these
# counts move by well under 1%). For each server and each of GET /healthz and POST decide:
# 400 requests to warm up, then instrumentation on, REQUESTS requests over 8 keep-alive
# connections from a small Python client, instrumentation off; the count divided by
# REQUESTS. fechner runs with its per-request log line on (to a file) and off. Prints a
# markdown table of instructions per request and the ratio anchor ÷ fechner (1 = as lean as
# the anchor; throughput on an idle core goes as this ratio).
#
# Usage: bench/floor-instructions.sh     (from anywhere in the repository)
# Environment: REQUESTS (4000), CARGO_TARGET_DIR (target), SKIP_BUILD (unset).
set -euo pipefail

REQUESTS="${REQUESTS:-4000}"
[[ "$REQUESTS" =~ ^[1-9][0-9]*$ ]] || { echo "REQUESTS must be a positive integer" >&2; exit 2; }
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"
for tool in valgrind callgrind_control python3 curl; do
  command -v "$tool" >/dev/null 2>&1 || { echo "$tool is needed (Debian: valgrind, python3, curl)" >&2; exit 2; }
done

# shellcheck source=bench/common.sh
source "$here/common.sh"
release_binary
anchor_binary

work="$(mktemp -d)"
pid=""
cleanup() {
  [[ -n "$pid" ]] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT

# drive PORT METHOD PATH BODY N: N requests over 8 keep-alive connections.
drive() {
  python3 - "$@" <<'PY'
import http.client, sys, threading
port, method, path, body, n = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5])
def worker(count):
    c = http.client.HTTPConnection("127.0.0.1", int(port))
    for _ in range(count):
        if method == "GET":
            c.request("GET", path)
        else:
            c.request("POST", path, body=body, headers={"content-type": "application/json"})
        r = c.getresponse(); r.read()
        assert r.status == 200, (r.status, path)
threads = [threading.Thread(target=worker, args=(n // 8 + (1 if i < n % 8 else 0),)) for i in range(8)]
[t.start() for t in threads]; [t.join() for t in threads]
PY
}

# measure NAME HEALTH_PATH DECIDE_PATH DECIDE_BODY COMMAND…: instructions per request of
# /healthz and decide, printed as "NAME healthz decide".
measure() {
  local name="$1" health="$2" decide="$3" body="$4"
  shift 4
  local port out="$work/$name.out"
  port="$(free_port)"
  local cmd=("$@")
  cmd=("${cmd[@]//PORT/$port}")
  valgrind --tool=callgrind --instr-atstart=no --callgrind-out-file="$out.%p" \
    "${cmd[@]}" >"$work/$name.log" 2>&1 &
  pid=$!
  for _ in $(seq 1 600); do
    curl -sf -o /dev/null "http://127.0.0.1:$port$health" && break
    sleep 0.1
  done
  local result=("$name")
  for target in "GET $health -" "POST $decide $body"; do
    read -r method path payload <<<"$target"
    drive "$port" "$method" "$path" "$payload" 400
    callgrind_control -z "$pid" >/dev/null 2>&1
    callgrind_control -i on "$pid" >/dev/null 2>&1
    drive "$port" "$method" "$path" "$payload" "$REQUESTS"
    callgrind_control -i off "$pid" >/dev/null 2>&1
    callgrind_control -d "$pid" >/dev/null 2>&1
    sleep 0.5
    local total
    total="$(cat "$out".* 2>/dev/null | awk '/^summary:/ { s += $2 } /^totals:/ { t += $2 } END { print (t > 0 ? t : s) }')"
    rm -f "$out".*
    result+=("$((total / REQUESTS))")
  done
  kill "$pid" 2>/dev/null; wait "$pid" 2>/dev/null || true
  pid=""
  echo "${result[*]}"
}

decide_body='{"state":"0,0","discount":{"kind":"horizon","steps":20}}'
anchor_body='{"state":0,"discount":{"kind":"horizon","steps":20}}'
echo "measuring under callgrind ($REQUESTS requests each)" >&2
a="$(measure anchor /healthz /decide "$anchor_body" "$anchor_bin" 127.0.0.1:PORT)"
export NO_COLOR=1
on="$(RUST_LOG=info measure fechner-log-on /healthz /v1/libraries/fig5/decide "$decide_body" \
  "$bin" serve --addr 127.0.0.1:PORT --policies "$work/none")"
off="$(RUST_LOG=info,fechner::request=warn measure fechner-log-off /healthz /v1/libraries/fig5/decide \
  "$decide_body" "$bin" serve --addr 127.0.0.1:PORT --policies "$work/none")"
read -r _ a_h a_d <<<"$a"
read -r _ on_h on_d <<<"$on"
read -r _ off_h off_d <<<"$off"
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", a / b }'; }
echo
echo "| instructions per request | /healthz | decide | anchor ÷ fechner, /healthz | decide |"
echo "|---|---:|---:|---:|---:|"
echo "| anchor (bench/anchor) | $a_h | $a_d | 1.00 | 1.00 |"
echo "| fechner, request log on | $on_h | $on_d | $(ratio "$a_h" "$on_h") | $(ratio "$a_d" "$on_d") |"
echo "| fechner, request log off | $off_h | $off_d | $(ratio "$a_h" "$off_h") | $(ratio "$a_d" "$off_d") |"
