#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./rollout.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# Algorithm 1 run inside the server on the library's model: the horizon shrinks every step
# and the policy is re-selected.
LIBRARY="${LIBRARY:-fig5}"
curl -sS --fail-with-body --json '{"state": "0,0", "discount": {"kind": "horizon", "steps": 20}, "k": "exact", "seed": 7}' \
  "$BASE/v1/libraries/$LIBRARY/rollout"
echo
