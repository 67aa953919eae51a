#!/usr/bin/env bash
# Scale test: an open SIZE×SIZE gridworld (default 317: 100 489 states), slip 0.1, 8 reward
# cells, 8 goal policies, H = 256, 64 discount factors, built (on every core) to
# .safetensors; then `fechner serve` on it: time from process start to /readyz 200,
# resident memory (VmRSS) against the raw size of the arrays, and the wrk load of
# bench/load.sh against it.
#
# Usage: bench/scale.sh             (the gridworld above)
#        CASE=laplace bench/scale.sh (a Laplace-only library of 10^6 states × 8 policies ×
#                                     64 γ in float32: bench/scale-laplace.sh)
# Environment: SIZE (317), HORIZON (256), DURATION (seconds per wrk run, 10), KEEP (a
#              directory to keep the library in and reuse it; default: a temporary one),
#              CARGO_TARGET_DIR, SKIP_BUILD (unset); for CASE=laplace, those of
#              bench/scale-laplace.sh.
set -euo pipefail

case "${CASE:-grid}" in
  grid) ;;
  laplace) exec "$(dirname "${BASH_SOURCE[0]}")/scale-laplace.sh" ;;
  *) echo "CASE must be grid or laplace" >&2; exit 2 ;;
esac

SIZE="${SIZE:-317}"
HORIZON="${HORIZON:-256}"
GAMMAS=64
export DURATION="${DURATION:-10}"

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"
command -v python3 >/dev/null 2>&1 || { echo "python3 is needed" >&2; exit 2; }

# shellcheck source=bench/common.sh
source "$here/common.sh"
release_binary

work_dir

name="open$SIZE"
mkdir -p "$work/policies"
lib="$work/policies/$name.safetensors"
python3 "$here/scale_mdp.py" "$SIZE" >"$work/$name.mdp.json"
if [[ -s "$lib" && -s "$work/build.time" ]]; then
  echo "reusing $lib" >&2
else
  echo "fechner build $name ($SIZE×$SIZE, H = $HORIZON, $GAMMAS γ) on $(nproc) cores" >&2
  /usr/bin/time -f "%e %M" -o "$work/build.time" \
    "$bin" build "$work/$name.mdp.json" -o "$lib" --horizon "$HORIZON" --gammas "$GAMMAS" >&2
fi
read -r build_s build_kb <"$work/build.time"
file_bytes="$(stat -c %s "$lib")"

read -r n_states n_policies < <(python3 - "$lib" <<'PY'
import json, struct, sys
with open(sys.argv[1], "rb") as f:
    n = struct.unpack("<Q", f.read(8))[0]
    header = json.loads(f.read(n))
meta = json.loads(header["__metadata__"]["fechner"])
print(len(meta["states"]), len(meta["policies"]))
PY
)
raw_bytes=$(( n_policies * n_states * (HORIZON + GAMMAS) * 8 ))

# Load: process start to /readyz 200 (curl every 20 ms).
port="$(free_port)"
start_ns="$(date +%s%N)"
NO_COLOR=1 RUST_LOG=warn,fechner=info "$bin" serve --addr "127.0.0.1:$port" --policies "$work/policies" >"$work/server.log" 2>&1 &
server_pid=$!
ready=""
for _ in $(seq 1 3000); do
  if [[ "$(curl -s -o /dev/null -w '%{http_code}' "http://127.0.0.1:$port/readyz")" == 200 ]]; then
    ready="$(date +%s%N)"
    break
  fi
  kill -0 "$server_pid" 2>/dev/null || { echo "the server exited:" >&2; cat "$work/server.log" >&2; exit 1; }
  sleep 0.02
done
[[ -n "$ready" ]] || { echo "not ready within 60 s" >&2; cat "$work/server.log" >&2; exit 1; }
load_s="$(awk -v a="$start_ns" -v b="$ready" 'BEGIN { printf "%.2f", (b - a) / 1e9 }')"
rss_kb="$(awk '/^VmRSS:/ { print $2 }' "/proc/$server_pid/status")"
hwm_kb="$(awk '/^VmHWM:/ { print $2 }' "/proc/$server_pid/status")"
kill "$server_pid"
wait "$server_pid" 2>/dev/null || true
server_pid=""

mib() { awk -v b="$1" 'BEGIN { printf "%.0f", b / 1048576 }'; }
echo
echo "scale: $name, $n_states states × $n_policies policies, H = $HORIZON, $GAMMAS γ; $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
echo
echo "| figure | value |"
echo "|---|---:|"
echo "| raw arrays (timelines + values, f64) | $(mib "$raw_bytes") MiB |"
echo "| file (.safetensors) | $(mib "$file_bytes") MiB |"
echo "| build wall time | $build_s s |"
echo "| build peak RSS | $(mib $((build_kb * 1024))) MiB ($(awk -v a="$build_kb" -v b="$raw_bytes" 'BEGIN { printf "%.2f", a * 1024 / b }')× raw) |"
echo "| serve: start to /readyz 200 | $load_s s (target < 5 s) |"
echo "| serve: VmRSS when ready | $(mib $((rss_kb * 1024))) MiB ($(awk -v a="$rss_kb" -v b="$raw_bytes" 'BEGIN { printf "%.2f", a * 1024 / b }')× raw) |"
echo "| serve: VmHWM (peak) while loading | $(mib $((hwm_kb * 1024))) MiB ($(awk -v a="$hwm_kb" -v b="$raw_bytes" 'BEGIN { printf "%.2f", a * 1024 / b }')× raw) |"
echo

# The load test on it (state at the centre: the start).
centre="$((SIZE / 2)),$((SIZE / 2))"
SKIP_BUILD=1 FECHNER_POLICIES="$work/policies" FECHNER_LIBRARY="$name" DECIDE_STATE="$centre" \
  "$here/load.sh"
