#!/usr/bin/env bash
# record-overhead.sh — what `--record` costs `cogmap sim`, and that the
# replay of the recording gives the same map.
#
#   tests/scripts/record-overhead.sh [PAIRS]     (default 8)
#
# Builds the release `cogmap`, then runs PAIRS interleaved pairs of
# `cogmap sim --world lab --seed 1 --duration 1800`, without and with
# `--record`, each in a fresh --state-dir, and prints the median of each
# report's `wall_time_s` (the run itself, not the process start) and their
# ratio. Then replays one recording and compares the `map.json` files of
# the recorded run, the unrecorded run and the replay byte for byte.
# Exits 1 if the maps differ (the ratio is only printed: a shared machine
# is noisy).
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
pairs=${1:-8}
cargo build --release -p cogmap-runtime >/dev/null
bin=target/release/cogmap
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for i in $(seq 1 "$pairs"); do
  "$bin" sim --world lab --seed 1 --duration 1800 --state-dir "$work/n$i" \
    --report "$work/n$i.json" >/dev/null 2>&1
  "$bin" sim --world lab --seed 1 --duration 1800 --state-dir "$work/r$i" \
    --report "$work/r$i.json" --record "$work/r$i.mcap" >/dev/null 2>&1
done
python3 - "$work" "$pairs" <<'PY'
import json, statistics, sys
work, pairs = sys.argv[1], int(sys.argv[2])
wall = lambda k: statistics.median(
    json.load(open(f"{work}/{k}{i}.json"))["wall_time_s"] for i in range(1, pairs + 1))
n, r = wall("n"), wall("r")
print(f"sim lab seed 1, 1800 s: median wall {n:.3f} s without --record, {r:.3f} s with ({r / n:.3f}x)")
PY
"$bin" replay "$work/r1.mcap" --state-dir "$work/replay" >/dev/null 2>&1
cmp "$work/r1/map.json" "$work/n1/map.json"
cmp "$work/r1/map.json" "$work/replay/map.json"
echo "map.json: recorded run = unrecorded run = replay"
