#!/usr/bin/env bash
# The "Does adapting help?" table of docs/guides/training-and-rollouts.md: MB and GBAC trained with the quick preset, then MB,
# MB+DE and GBAC on the cheetah's disabled-joint test tasks (a), (b), (c) with seeds 0-4.
# Prints one line per rollout: method task seed {"return", "pre_error_median", "post_error_median"}.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
L=./target/release/limber
$L train --preset quick --rule mb --out runs/cmp-mb 2>/dev/null | tail -1
$L train --preset quick --rule gbac --out runs/cmp-gbac 2>/dev/null | tail -1
for task in a b c; do
  for seed in 0 1 2 3 4; do
    for method in gbac mb de; do
      ck=runs/cmp-gbac; rule=()
      [ "$method" != gbac ] && ck=runs/cmp-mb
      [ "$method" = de ] && rule=(--rule de)
      echo "$method $task $seed $($L rollout --checkpoint $ck/checkpoint.safetensors --task $task --seed $seed "${rule[@]}" \
        --out runs/cmp/$method-$task-$seed --json 2>/dev/null | tail -1)"
    done
  done
done
