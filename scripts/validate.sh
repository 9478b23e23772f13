#!/usr/bin/env bash
# Mean return of a checkpoint on its training distribution, over validation seeds that no test
# uses (100-104 by default; SEEDS="…" for others), with the median over seeds of each rollout's
# median K-step error before and after adaptation: what the standard preset was tuned on
# (docs/notes/learned-control-at-standard.md).
#   scripts/validate.sh CHECKPOINT TASK_FILE [extra `limber rollout` flags…]
set -euo pipefail
ck=$1; task=$2; shift 2
limber=${LIMBER:-./target/release/limber}
seeds=${SEEDS:-100 101 102 103 104}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for s in $seeds; do
  "$limber" rollout --checkpoint "$ck" --task-file "$task" --seed "$s" --out "$out/$s" --json "$@" 2>/dev/null | tail -1 >> "$out/lines"
done
python3 - "$ck" "$out/lines" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[2])]
med = lambda k: round(statistics.median(r[k] for r in rows), 5)
print(json.dumps({"checkpoint": sys.argv[1], "mean": round(statistics.mean(r["return"] for r in rows), 1),
                  "pre": med("pre_error_median"), "post": med("post_error_median"),
                  "returns": [round(r["return"], 1) for r in rows]}))
PY
