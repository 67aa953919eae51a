#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./model.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# The MDP the library was built from: for fig5, the gridworld's map and rewards.
LIBRARY="${LIBRARY:-fig5}"
curl -sS --fail-with-body "$BASE/v1/libraries/$LIBRARY/model"
echo
