#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./decide-heads.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# An agent's own heads: two rows (policies "near": reward 1 three steps away; "far": reward 3
# twelve steps away), V_γ = reward · γ^(steps − 1) on 10 discount factors. Within 8 steps only
# the near reward counts; within 40 the far one is worth more.
gammas='[0.5, 0.7, 0.8, 0.9, 0.95, 0.97, 0.98, 0.99, 0.995, 0.999]'
values='[[0.25, 0.49, 0.64, 0.81, 0.9025, 0.9409, 0.9604, 0.9801, 0.990025, 0.998001],
  [0.00146484375, 0.05931980229, 0.2576980378, 0.9414317883, 1.706400277, 2.145904209, 2.402194052, 2.686014763, 2.839063739, 2.967164506]]'
for steps in 8 40; do
  curl -sS --fail-with-body --json "{\"gammas\": $gammas, \"values\": $values, \"names\": [\"near\", \"far\"],
    \"discount\": {\"kind\": \"horizon\", \"steps\": $steps}, \"precision\": 1e-6}" "$BASE/v1/decide"
  echo
done
