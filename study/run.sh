#!/usr/bin/env bash
# study/run.sh NAME METHOD SEED [extra flags...]: one fewshot_pbrl run of the demo's settings into runs/NAME
set -euo pipefail
cd "$(dirname "$0")"
name=$1 method=$2 seed=$3; shift 3
bin=${BIN:-../build/release/examples/fewshot_pbrl}
ckpt=${CKPT:-runs/pre64.ckpt}
rh=${RH:-64,64}
pre=(); [ "$method" = fewshot ] || [ "$method" = init ] && pre=(--pretrained "$ckpt")
rm -rf "runs/$name"
nice "$bin" --env point_mass --goal -0.75,0.8 --seed "$seed" --reward-hidden "$rh" --sac-hidden 64,64 \
  --batch-size 128 --episode-steps "${EP:-300}" --steps "${STEPS:-60000}" --warmup 1000 --session-every "${SE:-1000}" \
  --queries "${Q:-36}" --per-session "${PS:-6}" --eval-every 2000 --eval-episodes 10 --threads 1 --method "$method" "${pre[@]}" \
  --out "runs/$name" "$@" > "runs/$name.log" 2>&1
python3 - "runs/$name" <<'PY'
import json,sys,csv
s=json.load(open(sys.argv[1]+"/summary.json"))
r=[float(x["eval_return"]) for x in csv.DictReader(open(sys.argv[1]+"/metrics.csv"))]
sr=[float(x["eval_success_rate"]) for x in csv.DictReader(open(sys.argv[1]+"/metrics.csv"))] if "eval_success_rate" in open(sys.argv[1]+"/metrics.csv").readline() else []
print("%s: return %.1f success %.2f dist %.3f last5ret %.1f last5succ %s %.0fs" % (sys.argv[1], s["final_eval_return"], s["final_success_rate"], s["final_goal_distance"], sum(r[-5:])/5, ("%.2f"%(sum(sr[-5:])/5)) if sr else "?", s["wall_seconds"]))
PY
