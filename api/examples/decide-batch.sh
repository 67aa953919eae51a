#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./decide-batch.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# Three decisions in one call; the third request is invalid and gets its own problem.
LIBRARY="${LIBRARY:-fig5}"
curl -sS --fail-with-body --json @- "$BASE/v1/libraries/$LIBRARY/decide/batch" <<'JSON'
{"requests": [
  {"id": 1, "state": "0,0", "discount": {"kind": "horizon", "steps": 20}},
  {"id": 2, "state": "0,0", "discount": {"kind": "hyperbolic", "rate": 0.2, "deadline": 30}, "k": 50},
  {"id": 3, "state": "0,0", "discount": {"kind": "exponential", "gamma": 1.5}}
]}
JSON
echo
