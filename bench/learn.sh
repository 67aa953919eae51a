#!/usr/bin/env bash
# Learning while serving, measured in one run (reference §7.10):
#   1. ingestion: wrk posting batches of BATCH transitions (default 1000) to fig5 on one
#      server with the embedded log (group commit), LEARN_CONNECTIONS connections;
#      transitions/s, checked against the server's own count;
#   2. publish time: a 10^4-state library (bench/open100.mdp.json, 5 goal policies,
#      64 γ, H = 256) re-evaluated on its estimate: the seconds of each of PUBLISHES
#      versions, as the server reports them (fechner_learning_last_publish_seconds);
#   3. decide while learning: wrk decide on fig5 without learning traffic, then with a
#      client posting LEARN_RATE batches of 1000 transitions a second (a version every
#      1000 transitions) beside it; the ratio of the two, and against a server without
#      --learn.
# Prints a markdown table.
#
# Usage: bench/learn.sh   Environment: DURATION (10), THREADS (2), CONNECTIONS (64),
#        LEARN_CONNECTIONS (8), BATCH (1000), LEARN_RATE (5), PUBLISHES (3), SKIP_BUILD.
set -euo pipefail
DURATION="${DURATION:-10}"
THREADS="${THREADS:-2}"
CONNECTIONS="${CONNECTIONS:-64}"
LEARN_CONNECTIONS="${LEARN_CONNECTIONS:-8}"
BATCH="${BATCH:-1000}"
LEARN_RATE="${LEARN_RATE:-5}"
PUBLISHES="${PUBLISHES:-3}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"
command -v wrk >/dev/null 2>&1 || { echo "wrk is needed (apt-get install wrk)" >&2; exit 2; }
# shellcheck source=bench/common.sh
source "$here/common.sh"
release_binary

work="$(mktemp -d)"
server_pids=()
feeder_pid=""
cleanup() {
  [[ -n "$feeder_pid" ]] && stop_pids "$feeder_pid"
  stop_pids "${server_pids[@]}"
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM
export LEARN_TOKEN="bench-token"

# start_server NAME POLICIES [serve options…]: sets base_NAME.
start_server() {
  local name="$1" policies="$2" log="$work/server-$1.log" addr="" pid
  shift 2
  NO_COLOR=1 RUST_LOG=warn,fechner::server=info "$bin" serve --addr 127.0.0.1:0 --policies "$policies" "$@" >"$log" 2>&1 &
  pid=$!
  server_pids+=("$pid")
  for _ in $(seq 1 1200); do
    addr="$(sed -n 's/.*listening on[^0-9]*\(127\.0\.0\.1:[0-9][0-9]*\).*/\1/p' "$log" | head -n 1)"
    [[ -n "$addr" ]] && break
    kill -0 "$pid" 2>/dev/null || { echo "the server exited:" >&2; cat "$log" >&2; exit 1; }
    sleep 0.1
  done
  [[ -n "$addr" ]] || { echo "the server printed no address:" >&2; cat "$log" >&2; exit 1; }
  wait_ready "http://$addr/readyz"
  printf -v "base_$name" '%s' "http://$addr"
}
learn_flags=(--learn --learn-token "$LEARN_TOKEN" --publish-interval 0)

# metric BASE NAME: the value of one sample of /metrics.
metric() {
  curl -sS "$1/metrics" | awk -v k="$2" '$1 == k { print $2 }'
}

# body MODEL_JSON N FILE: N random transitions of a gridworld (from its model document),
# each from a cell that is not a reward cell (where every action is offered).
body() {
  python3 - "$1" "$2" "$3" <<'PY'
import json, random, sys
grid = json.load(open(sys.argv[1]))["gridworld"]; n = int(sys.argv[2])
random.seed(1)
free = [f"{r},{c}" for r, row in enumerate(grid["map"]) for c, ch in enumerate(row) if ch in ".S"]
cells = [f"{r},{c}" for r, row in enumerate(grid["map"]) for c, ch in enumerate(row) if ch != "#"]
items = [{"s": random.choice(free), "a": random.randrange(4), "r": 0.0,
          "s2": random.choice(cells), "done": False} for _ in range(n)]
json.dump({"transitions": items}, open(sys.argv[3], "w"))
PY
}

wrk_run() {  # NAME CONNECTIONS SCRIPT: wrk into $work/NAME.txt, prints requests/s
  timeout "$((DURATION + 30))" wrk --threads "$THREADS" --connections "$2" --duration "${DURATION}s" \
    --timeout 10s --latency --script "$3" "$4" >"$work/$1.txt"
  awk '/^Requests\/sec:/ { print $2 }' "$work/$1.txt"
}

# 1. Ingestion.
start_server ingest "$work/none" "${learn_flags[@]}" --data-dir "$work/ingest" --publish-every 100000
curl -sS "$base_ingest/v1/libraries/fig5/model" >"$work/fig5.json"
body "$work/fig5.json" "$BATCH" "$work/batch.json"
export LEARN_BODY="$work/batch.json" FECHNER_LIBRARY=fig5
echo "wrk: ingestion, $LEARN_CONNECTIONS connections, batches of $BATCH" >&2
rps="$(wrk_run ingest "$LEARN_CONNECTIONS" "$here/learn-post.lua" "$base_ingest")"
accepted="$(metric "$base_ingest" 'fechner_learning_transitions_accepted_total{library="fig5"}')"
non2xx="$(awk '/Non-2xx/ { print $NF }' "$work/ingest.txt")"
ingest_rate="$(python3 -c "print(round($rps * $BATCH))")"

# 2. Publish time of a 10^4-state library.
mkdir -p "$work/big"
echo "building open100 (10^4 states)" >&2
"$bin" build "$repo/bench/open100.mdp.json" -o "$work/big/open100.json" --horizon 256 >/dev/null
start_server big "$work/big" "${learn_flags[@]}" --data-dir "$work/bigdata" --publish-every "$BATCH"
curl -sS "$base_big/v1/libraries/open100/model" >"$work/open100.json"
body "$work/open100.json" "$BATCH" "$work/big-batch.json"
publish_times=()
for i in $(seq 1 "$PUBLISHES"); do
  curl -sS -o /dev/null -H "authorization: Bearer $LEARN_TOKEN" --json @"$work/big-batch.json" \
    "$base_big/v1/libraries/open100/transitions"
  for _ in $(seq 1 600); do
    [[ "$(metric "$base_big" 'fechner_learning_version{library="open100"}')" == "$i" ]] && break
    sleep 0.05
  done
  publish_times+=("$(metric "$base_big" 'fechner_learning_last_publish_seconds{library="open100"}')")
done
stop_pids "${server_pids[-1]}"

# 3. Decide while learning.
export DECIDE_STATE="0,0"
start_server plain "$work/none"
start_server learning "$work/none" "${learn_flags[@]}" --data-dir "$work/learning" --publish-every 1000
echo "wrk: decide, no --learn" >&2
rps_plain="$(wrk_run plain "$CONNECTIONS" "$here/decide.lua" "$base_plain")"
echo "wrk: decide, --learn, idle" >&2
rps_idle="$(wrk_run idle "$CONNECTIONS" "$here/decide.lua" "$base_learning")"
python3 - "$base_learning" "$work/batch.json" "$LEARN_RATE" "$LEARN_TOKEN" <<'PY' &
import http.client, sys, time, urllib.parse
base, body, rate, token = sys.argv[1], open(sys.argv[2], "rb").read(), float(sys.argv[3]), sys.argv[4]
u = urllib.parse.urlparse(base)
c = http.client.HTTPConnection(u.hostname, u.port)
t = time.monotonic()
while True:
    c.request("POST", "/v1/libraries/fig5/transitions", body,
              {"content-type": "application/json", "authorization": "Bearer " + token})
    c.getresponse().read()
    t += 1.0 / rate
    time.sleep(max(0.0, t - time.monotonic()))
PY
feeder_pid=$!
sleep 1
v0="$(metric "$base_learning" 'fechner_learning_version{library="fig5"}')"
echo "wrk: decide, --learn, $LEARN_RATE batches/s" >&2
rps_busy="$(wrk_run busy "$CONNECTIONS" "$here/decide.lua" "$base_learning")"
v1="$(metric "$base_learning" 'fechner_learning_version{library="fig5"}')"
stop_pids "$feeder_pid"
feeder_pid=""

python3 - <<PY
ingest, accepted, non2xx = $ingest_rate, float("$accepted" or 0), "${non2xx:-0}"
times = [float(x) for x in "${publish_times[*]}".split()]
plain, idle, busy = $rps_plain, $rps_idle, $rps_busy
print("| what | figure | target | met |")
print("|---|---:|---|---|")
print(f"| ingestion, batches of $BATCH, embedded log, $LEARN_CONNECTIONS connections | {ingest:,.0f} transitions/s ({accepted:,.0f} acknowledged in ${DURATION} s; non-2xx: {non2xx}) | >= 50 000/s | {'yes' if ingest >= 50000 else 'no'} |")
print(f"| publish of a 10^4-state library (open100: 5 policies, 64 γ, H = 256) | {', '.join(f'{t:.3f}' for t in times)} s | < 1 s | {'yes' if times and max(times) < 1 else 'no'} |")
print(f"| decide, no --learn | {plain:,.0f} req/s | | |")
print(f"| decide, --learn, no transitions | {idle:,.0f} req/s ({idle/plain:.2f}x) | | |")
print(f"| decide while learning ($LEARN_RATE batches of 1000/s, versions $v0 → $v1) | {busy:,.0f} req/s: {busy/idle:.2f}x idle, {busy/plain:.2f}x no --learn | >= 0.8x | {'yes' if busy >= 0.8 * plain else 'no'} |")
PY
