#!/usr/bin/env bash
# The deep agent end to end (examples/agent/corridor.py): learn multi-γ heads for two fixed
# policies on the Corridor environment, export them to ONNX as a model library, serve it with
# the real binary on a free port, and play seeded episodes of the environment for several
# horizons through the service, against each single policy; fails unless the first choice
# follows the horizon (near for T <= 10, far for T >= 40) and, over all the horizons, the
# horizon-aware agent's mean return is above each single policy's.
#
#   examples/agent/run.sh                      # the binary: $FECHNER_BIN or target/debug/fechner
#   EPISODES=500 SAMPLES=400000 examples/agent/run.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
bin="${FECHNER_BIN:-$root/target/debug/fechner}"
episodes="${EPISODES:-200}"
samples="${SAMPLES:-200000}"
python="${PYTHON:-python3}"

if [ ! -x "$bin" ]; then
  echo "agent: no fechner binary at $bin (cargo build, or set FECHNER_BIN)" >&2
  exit 1
fi

work="$(mktemp -d)"
server=""
cleanup() {
  if [ -n "$server" ]; then
    kill "$server" 2>/dev/null || true
    wait "$server" 2>/dev/null || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT

echo "== venv: numpy, onnx, gymnasium and the fechner package (python/)"
venv="${VENV:-$work/venv}"
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
"$venv/bin/pip" install --quiet --disable-pip-version-check numpy onnx "$root/python[gymnasium]"
py="$venv/bin/python"

echo "== learn the heads and export the network ($samples simulated episodes per policy)"
"$py" "$here/corridor.py" train "$work/policies" --samples "$samples"

echo "== serve the model library on a free port"
"$bin" serve --policies "$work/policies" --addr 127.0.0.1:0 >"$work/serve.log" 2>&1 &
server=$!
addr=""
for _ in $(seq 1 300); do
  addr="$(sed -n 's/.*listening on \([0-9.:]*\).*/\1/p' "$work/serve.log" | head -n 1)"
  [ -n "$addr" ] && break
  if ! kill -0 "$server" 2>/dev/null; then
    cat "$work/serve.log" >&2
    echo "agent: the server stopped" >&2
    exit 1
  fi
  sleep 0.1
done
[ -n "$addr" ] || { cat "$work/serve.log" >&2; echo "agent: no address" >&2; exit 1; }

echo "== play: $episodes seeded episodes per horizon"
"$py" "$here/corridor.py" play "http://$addr" --episodes "$episodes" --check
echo "agent: passed"
