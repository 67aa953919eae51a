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

# need_wrk: installs wrk (Debian package wrk) where it is missing.
need_wrk() {
  command -v wrk >/dev/null 2>&1 && return 0
  echo "installing wrk (Debian package wrk)" >&2
  local sudo=""
  [[ "$(id -u)" == 0 ]] || sudo="sudo"
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends wrk >/dev/null
}

# free_port: prints a loopback TCP port free at the time of asking.
free_port() {
  python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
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

# anchor_binary: builds bench/anchor (the minimal axum service) in release unless SKIP_BUILD is
# set, and sets `anchor_bin` to its path (under CARGO_TARGET_DIR/anchor).
anchor_binary() {
  local target_dir="${CARGO_TARGET_DIR:-$repo/target}"
  [[ "$target_dir" = /* ]] || target_dir="$repo/$target_dir"
  if [[ -z "${SKIP_BUILD:-}" ]]; then
    echo "building the anchor (bench/anchor)" >&2
    (cd "$repo/bench/anchor" && cargo build --release --locked --quiet --target-dir "$target_dir/anchor")
  fi
  anchor_bin="$target_dir/anchor/release/axum-min"
}

# work_dir: sets `work` to KEEP (made if missing, kept) or a new temporary directory, and
# installs a cleanup that stops `server_pid` (if set) and removes a temporary `work`.
work_dir() {
  if [[ -n "${KEEP:-}" ]]; then
    work="$KEEP"
    mkdir -p "$work"
  else
    work="$(mktemp -d)"
  fi
  server_pid=""
  trap '[[ -z "$server_pid" ]] || stop_pids "$server_pid"; [[ -n "${KEEP:-}" ]] || rm -rf "$work"' EXIT
  trap 'exit 130' INT TERM
}
