#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./decide-heads-batch.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# One grid and spec, a value matrix per environment (three environments, two rows each; the
# third matrix has a short row and fails on its own).
curl -sS --fail-with-body --json '{"gammas": [0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 0.999],
  "discount": {"kind": "horizon", "steps": 10}, "precision": 1e-4,
  "values": [[[1, 1, 1, 1, 1, 1, 1, 1], [0, 0, 0.1, 0.2, 0.6, 1.2, 2.5, 2.9]],
             [[0, 0, 0.1, 0.2, 0.6, 1.2, 2.5, 2.9], [1, 1, 1, 1, 1, 1, 1, 1]],
             [[1, 1, 1], [1, 1, 1, 1, 1, 1, 1, 1]]]}' "$BASE/v1/decide/batch"
echo
