#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./healthz.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# Liveness: {"status":"ok"} while the process runs.
curl -sS --fail-with-body "$BASE/healthz"
echo
