#!/usr/bin/env bash
# Scale test of a large Laplace-only library, as a trainer of multi-γ value heads writes it:
# STATES states × 8 policies × 64 γ of V_γ in float32 (10^6 states: 1.95 GiB of values),
# written as safetensors by bench/laplace_library.py (numpy, in a virtual environment of its
# own). Then `fechner serve` on it, RUNS times: time from process start to /readyz 200 and
# resident memory (VmRSS, and the part of it that is file pages: the mapped library and the
# binary) against the bytes of the arrays as stored, with the file in the page cache (it is
# read once before the first run); and one decision checked against the values in the file:
# numpy applies the spec's coefficients (POST /v1/weights for the file's grid) to the file's
# rows.
#
# Usage: bench/scale-laplace.sh
# Environment: STATES (1000000), RUNS (3), KEEP (a directory to keep the library in and
#              reuse it; default: a temporary one), CARGO_TARGET_DIR, SKIP_BUILD (unset).
set -euo pipefail

STATES="${STATES:-1000000}"
RUNS="${RUNS:-3}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"
command -v python3 >/dev/null 2>&1 || { echo "python3 is needed" >&2; exit 2; }

# shellcheck source=bench/common.sh
source "$here/common.sh"
release_binary

work_dir

if [[ ! -x "$work/venv/bin/python" ]]; then
  python3 -m venv "$work/venv"
  "$work/venv/bin/pip" install --quiet --disable-pip-version-check numpy
fi
mkdir -p "$work/policies"
lib="$work/policies/laplace.safetensors"
if [[ ! -s "$lib" ]]; then
  echo "writing $STATES states × 8 policies × 64 γ (float32) with numpy" >&2
  "$work/venv/bin/python" "$here/laplace_library.py" "$lib" --states "$STATES" >&2
fi
file_bytes="$(stat -c %s "$lib")"
array_bytes=$(( 8 * STATES * 64 * 4 + 8 * STATES * 4 + 64 * 8 ))
cat "$lib" >/dev/null

port="$(free_port)"
echo "| run | start → /readyz (ms) | VmRSS (MiB) | of which file pages (MiB) | VmRSS ÷ arrays |"
echo "|---:|---:|---:|---:|---:|"
for run in $(seq 1 "$RUNS"); do
  start_ns="$(date +%s%N)"
  NO_COLOR=1 RUST_LOG=warn "$bin" serve --addr "127.0.0.1:$port" --policies "$work/policies" \
    >"$work/server.log" 2>&1 &
  server_pid=$!
  ready=""
  for _ in $(seq 1 6000); do
    if [[ "$(curl -s -o /dev/null -w '%{http_code}' "http://127.0.0.1:$port/readyz")" == 200 ]]; then
      ready="$(date +%s%N)"
      break
    fi
    kill -0 "$server_pid" 2>/dev/null || { echo "the server exited:" >&2; cat "$work/server.log" >&2; exit 1; }
    sleep 0.005
  done
  [[ -n "$ready" ]] || { echo "not ready within 30 s" >&2; exit 1; }
  rss_kb="$(awk '/^VmRSS:/ { print $2 }' "/proc/$server_pid/status")"
  file_kb="$(awk '/^RssFile:/ { print $2 }' "/proc/$server_pid/status")"
  if [[ "$run" == 1 ]]; then
    curl -sS --fail-with-body -o "$work/decision.json" \
      --json "{\"state\": \"s$(( STATES / 2 ))\", \"discount\": {\"kind\": \"horizon\", \"steps\": 40}}" \
      "http://127.0.0.1:$port/v1/libraries/laplace/decide"
    # The same spec's coefficients for the file's grid (POST /v1/weights, reference §7.11):
    # applied to the file's rows by numpy below, they must give the decision's values.
    "$work/venv/bin/python" - "$lib" "$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["k"])' "$work/decision.json")" \
      >"$work/weights-request.json" <<'PY'
import json, struct, sys
import numpy as np
with open(sys.argv[1], "rb") as f:
    n = struct.unpack("<Q", f.read(8))[0]
    header = json.loads(f.read(n))
    start = 8 + n
    begin, end = header["gammas"]["data_offsets"]
    f.seek(start + begin)
    gammas = np.frombuffer(f.read(end - begin), dtype="<f8")
defaults = json.loads(header["__metadata__"]["fechner"]).get("defaults", {})
print(json.dumps({"gammas": [float(g) for g in gammas], "discount": {"kind": "horizon", "steps": 40},
                  "precision": defaults.get("precision", 1e-7), "horizon": defaults["horizon"],
                  "k": int(sys.argv[2])}))
PY
    curl -sS --fail-with-body -o "$work/weights.json" --json @"$work/weights-request.json" \
      "http://127.0.0.1:$port/v1/weights"
  fi
  stop_pids "$server_pid"
  server_pid=""
  awk -v run="$run" -v ms="$(( (ready - start_ns) / 1000000 ))" -v kb="$rss_kb" -v fkb="$file_kb" \
    -v arrays="$array_bytes" \
    'BEGIN { printf "| %d | %d | %.0f | %.0f | %.2f |\n", run, ms, kb / 1024, fkb / 1024, kb * 1024 / arrays }'
done
echo
echo "library: $STATES states × 8 policies × 64 γ, float32; file $(( file_bytes / 1048576 )) MiB," \
  "arrays as stored $(( array_bytes / 1048576 )) MiB; load average $(cut -d' ' -f1-3 /proc/loadavg)"
"$work/venv/bin/python" - "$lib" "$work/decision.json" "$work/weights.json" "$(( STATES / 2 ))" <<'PY'
import json, struct, sys
import numpy as np
lib, decision, weights, s = sys.argv[1], json.load(open(sys.argv[2])), json.load(open(sys.argv[3])), int(sys.argv[4])
with open(lib, "rb") as f:
    n = struct.unpack("<Q", f.read(8))[0]
    header = json.loads(f.read(n))
values = np.memmap(lib, dtype="<f4", mode="r", offset=8 + n + header["values"]["data_offsets"][0],
                   shape=tuple(header["values"]["shape"]))
c = np.array(weights["coefficients"])
rows = values[:, s, :].astype(np.float64)
expected = rows @ c
scale = np.abs(rows) @ np.abs(c)  # what rounding in the sum is relative to
got = np.array([v["value"] for v in decision["values"]])
assert decision["state"] == f"s{s}" and got.shape == expected.shape, decision
worst = float(np.max(np.abs(got - expected) / scale))
assert worst < 1e-12, (got, expected)
assert decision["policy"] == f"P{int(np.argmax(expected))}", decision
print(f"decision at s{s}: policy {decision['policy']}, value {decision['value']:.6f}, k = {decision['k']};"
      f" its 8 values are the file's row times POST /v1/weights' coefficients, computed by numpy"
      f" (largest difference {worst:.1e} of Σ|c·V|)")
PY
