#!/usr/bin/env bash
# Times `fechner build` of an open 100×100 gridworld with 5 goal policies,
# 64 discount factors and H = 1024 (writing the library file included), and
# reports peak memory and the file's size.
#   bench/build.sh [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-3}"
cargo build --release --quiet
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
echo "| run | wall s | peak RSS MiB | file MiB |"
echo "|---|---|---|---|"
for i in $(seq 1 "$runs"); do
  /usr/bin/time -f "%e %M" -o "$out/time" \
    target/release/fechner build bench/open100.mdp.json -o "$out/open100.json" \
    --gammas 64 --horizon 1024 2>/dev/null
  read -r wall rss < "$out/time"
  size=$(stat -c %s "$out/open100.json")
  printf '| %d | %s | %.0f | %.0f |\n' "$i" "$wall" "$(echo "$rss / 1024" | bc -l)" "$(echo "$size / 1048576" | bc -l)"
done
