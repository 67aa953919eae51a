#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./decide.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# The best policy at the start for rewards within 20 steps, with the library's default k.
LIBRARY="${LIBRARY:-fig5}"
curl -sS --fail-with-body --json '{"state": "0,0", "discount": {"kind": "horizon", "steps": 20}}' \
  "$BASE/v1/libraries/$LIBRARY/decide"
echo
