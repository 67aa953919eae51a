#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./openapi.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# This API's OpenAPI document, as JSON (the same as api/openapi.yaml).
curl -sS --fail-with-body "$BASE/openapi.json"
echo
