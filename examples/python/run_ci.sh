#!/usr/bin/env bash
# The fechner package's gymnasium agent against the real service: export
# FrozenLake from gymnasium, build a library from it, serve it on a free port,
# and let the agent play the real environment for a bounded number of episodes
# (examples/python/play_gymnasium.py, the package installed from python/); fails
# unless the agent's measured return agrees with its exact expected return
# and that return does not exceed the finite-horizon optimum.
#
#   examples/python/run_ci.sh            # the binary: $FECHNER_BIN or target/debug/fechner
#   EPISODES=500 HORIZON=20 examples/python/run_ci.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
bin="${FECHNER_BIN:-$root/target/debug/fechner}"
episodes="${EPISODES:-200}"
horizon="${HORIZON:-20}"
python="${PYTHON:-python3}"

if [ ! -x "$bin" ]; then
  echo "run_ci: no fechner binary at $bin (cargo build, or set FECHNER_BIN)" >&2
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

echo "== venv and the fechner package (python/, with the gymnasium extra)"
venv="${VENV:-$work/venv}"
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
"$venv/bin/pip" install --quiet --disable-pip-version-check "$root/python[gymnasium]"
py="$venv/bin/python"

echo "== export FrozenLake-v1 (is_slippery=True) and build its library"
mkdir -p "$work/mdp" "$work/policies"
"$py" "$here/export_gymnasium.py" "$work/mdp" frozenlake
"$bin" build "$work/mdp/frozenlake.mdp.json" -o "$work/policies/frozenlake.json" \
  --policies optimal:0.9,0.99

echo "== serve on a free port"
"$bin" serve --policies "$work/policies" --addr 127.0.0.1:0 --log-format json \
  >"$work/serve.log" 2>&1 &
server=$!
addr=""
for _ in $(seq 1 100); do
  addr="$(sed -n 's/.*listening on \([0-9.:]*\).*/\1/p' "$work/serve.log" | head -n 1)"
  [ -n "$addr" ] && break
  if ! kill -0 "$server" 2>/dev/null; then
    cat "$work/serve.log" >&2
    echo "run_ci: the server stopped" >&2
    exit 1
  fi
  sleep 0.1
done
if [ -z "$addr" ]; then
  cat "$work/serve.log" >&2
  echo "run_ci: the server did not report its address" >&2
  exit 1
fi
echo "listening on $addr"

echo "== play FrozenLake: $episodes episodes, horizon $horizon"
(cd "$here" && "$py" play_gymnasium.py --url "http://$addr" --mdp "$work/mdp/frozenlake.mdp.json" \
  --library frozenlake --env frozenlake --horizon "$horizon" --episodes "$episodes" --check)
echo "== a wrong --library is a message, not a traceback"
set +e
(cd "$here" && "$py" play_gymnasium.py --url "http://$addr" --mdp "$work/mdp/frozenlake.mdp.json" \
  --library nope --env frozenlake --episodes 1) >"$work/wrong.out" 2>&1
code=$?
set -e
if [ "$code" != 2 ] || grep -q Traceback "$work/wrong.out" || ! grep -q "no library 'nope'" "$work/wrong.out"; then
  cat "$work/wrong.out" >&2
  echo "run_ci: a wrong --library should exit 2 with a message (exit $code)" >&2
  exit 1
fi
cat "$work/wrong.out"
echo "run_ci: python example passed"
