#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./weights.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# Coefficients c for value heads on a grid of 10 discount factors known to 1e-3: for heads
# V_j = Σ_t γ_j^t r_t, Σ_j c_j V_j is the Post-k value of a 20-step horizon (no library needed).
curl -sS --fail-with-body --json '{"gammas": [0.5, 0.7, 0.8, 0.9, 0.95, 0.97, 0.98, 0.99, 0.995, 0.999],
  "discount": {"kind": "horizon", "steps": 20}, "precision": 0.001}' "$BASE/v1/weights"
echo
