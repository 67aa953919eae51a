#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./readyz.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# Readiness: 200 once the libraries are loaded, 503 before.
curl -sS --fail-with-body "$BASE/readyz"
echo
