#!/usr/bin/env bash
# same-reports.sh — checks that two commits give the same `cogmap sim` reports.
#
#   tests/scripts/same-reports.sh [BASE [HEAD]]     (defaults: main, HEAD)
#
# Exports each commit with `git archive`, builds its release `cogmap` (one
# shared target directory under target/same-reports, so dependencies build
# once), runs `cogmap sim --world W --seed S --report F` for a handful of
# worlds and seeds with each binary, removes the fields that measure the host
# (`wall_time_s`, and `speedup` = sim_time_s / wall_time_s) with jq, and diffs
# the rest byte for byte. Every run gets a fresh --state-dir. Exits 0 when
# every report is identical, 1 otherwise.
# Set CASES to override the runs ("world seed [config]" per line).
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"

base=${1:-main}
head=${2:-HEAD}
work=target/same-reports
mkdir -p "$work"

default_cases='lab 1
lab 2
lab 3
khepera-rooms 1
generated:khepera:3 1
office 7 config/examples/nomad200-sim.toml'
cases=${CASES:-$default_cases}

build() { # rev -> path of its cogmap binary
  local rev=$1 sha src
  sha=$(git rev-parse --short=12 "$rev^{commit}")
  src=$work/src-$sha
  if [ ! -x "$work/cogmap-$sha" ]; then
    rm -rf "$src" && mkdir -p "$src"
    git archive "$sha" | tar -x -C "$src"
    cargo build --quiet --release --locked -p cogmap-runtime --bin cogmap \
      --manifest-path "$src/Cargo.toml" --target-dir "$work/target" >&2
    cp "$work/target/release/cogmap" "$work/cogmap-$sha"
  fi
  echo "$work/cogmap-$sha"
}

run_all() { # binary outdir
  local bin=$1 out=$2 world seed config
  mkdir -p "$out"
  while read -r world seed config; do
    [ -n "$world" ] || continue
    local name=${world//[:\/]/_}-$seed
    local extra=() state
    [ -n "${config:-}" ] && extra=(--config "$config")
    # A fresh state directory per run: a config's own state.dir would be
    # shared (and resumed) between runs.
    state=$(mktemp -d "${TMPDIR:-/tmp}/same-reports.XXXXXX")
    "$bin" sim "${extra[@]}" --world "$world" --seed "$seed" --state-dir "$state" \
      --report "$out/$name.raw.json" >/dev/null 2>"$out/$name.log"
    rm -rf "$state"
    jq -S 'del(.wall_time_s, .speedup)' "$out/$name.raw.json" >"$out/$name.json"
  done <<<"$cases"
}

base_bin=$(build "$base")
head_bin=$(build "$head")
echo "base $base = $base_bin"
echo "head $head = $head_bin"
run_all "$base_bin" "$work/reports-base" &
run_all "$head_bin" "$work/reports-head"
wait

status=0
while read -r world seed config; do
  [ -n "$world" ] || continue
  name=${world//[:\/]/_}-$seed
  if cmp -s "$work/reports-base/$name.json" "$work/reports-head/$name.json"; then
    echo "same      $world seed $seed ${config:-}"
  else
    echo "DIFFERENT $world seed $seed ${config:-}"
    diff "$work/reports-base/$name.json" "$work/reports-head/$name.json" | head -20 || true
    status=1
  fi
done <<<"$cases"
exit $status
