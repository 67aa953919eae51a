#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./timeline.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# Policy A's Post-k timeline at the start, at 16 log-spaced points of future time.
LIBRARY="${LIBRARY:-fig5}"
curl -sS --fail-with-body -G "$BASE/v1/libraries/$LIBRARY/timeline" \
  --data-urlencode 'state=0,0' --data-urlencode 'policy=A' \
  --data-urlencode 'k=30' --data-urlencode 'points=16'
echo
