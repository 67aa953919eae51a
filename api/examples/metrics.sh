#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./metrics.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# Prometheus text: requests, latencies, decisions by library, errors by kind.
curl -sS --fail-with-body "$BASE/metrics"
