#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./admin-reload.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# Re-read the libraries. Needs the server's admin token (FECHNER_ADMIN_TOKEN); without one
# the route is disabled.
if [[ -z "${FECHNER_ADMIN_TOKEN:-}" ]]; then
  echo "set FECHNER_ADMIN_TOKEN to the token the server was started with" >&2
  exit 1
fi
curl -sS --fail-with-body -X POST -H "authorization: Bearer $FECHNER_ADMIN_TOKEN" "$BASE/admin/reload"
echo
