#!/usr/bin/env bash
# What `cosim run --live` costs a run (docs/live.md, Cost): the pump to t = 2 without --live,
# with --live and no client, and with --live and a client that subscribes to every channel
# and then reads nothing (nonreader.py), ROUNDS times alternating; the time per step from
# each run's summary. usage: bash examples/live/cost.sh [ROUNDS]   (cosim on PATH)
set -euo pipefail
rounds=${1:-3}
here=$(cd "$(dirname "$0")" && pwd)
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
export IOX2_LOG_LEVEL=Error
per_step() { grep -o 'in [0-9.]* s wall ([0-9.]* us per step' "$1"; }
for _ in $(seq "$rounds"); do
  cosim run pump --set time.t_end=2 --out "$dir/a.mcap" > "$dir/a.out" 2>&1
  echo "no --live:                  $(per_step "$dir/a.out")"
  cosim run pump --set time.t_end=2 --out "$dir/b.mcap" --live 127.0.0.1:0 > "$dir/b.out" 2>&1
  echo "--live, no client:          $(per_step "$dir/b.out")"
  cosim run pump --set time.t_end=2 --out "$dir/c.mcap" --live 127.0.0.1:0 > "$dir/c.out" 2> "$dir/c.err" &
  run=$!
  until grep -q "ws://" "$dir/c.err" 2>/dev/null; do sleep 0.05; done
  python3 "$here/nonreader.py" "$(grep -o 'ws://[0-9.:]*[0-9]' "$dir/c.err" | head -1)" 2>/dev/null &
  client=$!
  wait "$run"
  kill "$client"
  echo "--live, a client reading nothing: $(per_step "$dir/c.out")"
done
