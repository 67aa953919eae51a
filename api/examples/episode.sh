#!/usr/bin/env bash
# Usage: FECHNER_URL=http://127.0.0.1:8080 ./episode.sh
set -euo pipefail
BASE="${FECHNER_URL:-http://127.0.0.1:8080}"
# An episode on the gridworld: start at "0,0" with a 20-step horizon, take two steps (the
# server shifts the horizon to 19, then 18), then end it. The client plays the environment:
# it moves the way the decision says (slip 0, so the move always happens).
LIBRARY="${LIBRARY:-fig5}"

# A string field of a response: jq if installed, else the field's first occurrence.
field() {
  if command -v jq >/dev/null 2>&1; then
    jq -r "$1 // empty"
  else
    sed -nE "s/.*\"${1##*.}\"[[:space:]]*:[[:space:]]*\"([^\"]*)\".*/\1/p" | head -n 1
  fi
}

# The cell "row,col" one move away (a terminal state, with no action, stays put).
moved() {
  local row=${1%,*} col=${1#*,}
  case "$2" in
    up) row=$((row - 1)) ;;
    down) row=$((row + 1)) ;;
    left) col=$((col - 1)) ;;
    right) col=$((col + 1)) ;;
  esac
  echo "$row,$col"
}

state="0,0"
reply=$(curl -sS --fail-with-body --json "{\"state\": \"$state\", \"discount\": {\"kind\": \"horizon\", \"steps\": 20}}" \
  "$BASE/v1/libraries/$LIBRARY/episodes")
echo "$reply"
id=$(field .episode <<<"$reply")
[[ -n "$id" ]] || { echo "no episode id in the reply" >&2; exit 1; }

for _ in 1 2; do
  state=$(moved "$state" "$(field .decision.action <<<"$reply")")
  reply=$(curl -sS --fail-with-body --json "{\"state\": \"$state\"}" "$BASE/v1/episodes/$id/step")
  echo "$reply"
done

status=$(curl -sS --fail-with-body -X DELETE -o /dev/null -w '%{http_code}' "$BASE/v1/episodes/$id")
echo "DELETE /v1/episodes/$id: $status"
