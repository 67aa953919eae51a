#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./decide-k-exact.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# The same question on the undistorted timeline (k = "exact"), among two policies only,
# with an id that the decision echoes. Sent with an explicit content type instead of --json.
LIBRARY="${LIBRARY:-fig5}"
curl -sS --fail-with-body -H 'content-type: application/json' \
  -d '{"state": "0,0", "discount": {"kind": "horizon", "steps": 20}, "k": "exact", "policies": ["A", "C"], "id": "q1"}' \
  "$BASE/v1/libraries/$LIBRARY/decide"
echo
