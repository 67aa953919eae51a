# Sourced by the bench scripts (they set `repo` first): the release binary, readiness,
# and stopping the processes they started.

# release_binary: builds the release binary unless SKIP_BUILD is set, and sets `bin` to
# its path under CARGO_TARGET_DIR (default: the repository's target/).
release_binary() {
  if [[ -z "${SKIP_BUILD:-}" ]]; then
    echo "building the release binary" >&2
    (cd "$repo" && cargo build --release --quiet)
  fi
  local target_dir="${CARGO_TARGET_DIR:-$repo/target}"
  [[ "$target_dir" = /* ]] || target_dir="$repo/$target_dir"
  bin="$target_dir/release/fechner"
}

# wait_ready URL: waits up to 60 s for URL to answer 200.
wait_ready() {
  local url="$1"
  for _ in $(seq 1 600); do
    [[ "$(curl -s -o /dev/null -w '%{http_code}' "$url")" == 200 ]] && return 0
    sleep 0.1
  done
  echo "$url did not answer 200 within 60 s" >&2
  return 1
}

# stop_pids PID…: stops these processes (those still running) and waits for them.
stop_pids() {
  local pid
  for pid in "$@"; do
    kill "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
  done
}
