#!/usr/bin/env bash
# Mean return of a checkpoint on its training distribution, over validation seeds that no test
# uses (100-104 by default): what the standard preset was tuned on (README, "Learned control").
#   scripts/validate.sh CHECKPOINT TASK_FILE [extra `limber rollout` flags…]
set -euo pipefail
ck=$1; task=$2; shift 2
limber=${LIMBER:-./target/release/limber}
seeds=${SEEDS:-100 101 102 103 104}
out=$(mktemp -d)
sum=0; n=0; line=""
for s in $seeds; do
  r=$("$limber" rollout --checkpoint "$ck" --task-file "$task" --seed "$s" --out "$out/$s" --json "$@" 2>/dev/null | tail -1)
  ret=$(python3 -c "import json,sys; print(round(json.loads(sys.argv[1])['return'],1))" "$r")
  line="$line $ret"; sum=$(python3 -c "print($sum+$ret)"); n=$((n+1))
done
rm -rf "$out"
echo "{\"checkpoint\":\"$ck\",\"mean\":$(python3 -c "print(round($sum/$n,1))"),\"returns\":[$(echo $line | tr ' ' ',')]}"
