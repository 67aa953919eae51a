#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./library.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# One library's summary: states, policies, actions, horizon, default and largest k.
LIBRARY="${LIBRARY:-fig5}"
curl -sS --fail-with-body "$BASE/v1/libraries/$LIBRARY"
echo
