#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./libraries.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# The summaries of every library served.
curl -sS --fail-with-body "$BASE/v1/libraries"
echo
