#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./decide-error.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# An invalid spec (gamma must be in (0, 1)): a 422 problem whose detail names the field.
LIBRARY="${LIBRARY:-fig5}"
body=$(mktemp)
trap 'rm -f "$body"' EXIT
status=$(curl -sS -o "$body" -w '%{http_code}' \
  --json '{"state": "0,0", "discount": {"kind": "exponential", "gamma": 1.5}}' \
  "$BASE/v1/libraries/$LIBRARY/decide")
cat "$body"
echo
if [[ "$status" != 422 ]]; then
  echo "expected status 422, got $status" >&2
  exit 1
fi
