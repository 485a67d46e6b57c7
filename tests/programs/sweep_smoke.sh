#!/usr/bin/env bash
# Smoke test of scripts/sweep with tiny runs (ctest: programs.sweep.smoke).
#   sweep_smoke.sh SWEEP FEWSHOT_PBRL TINY_CKPT WORK
# Two methods x two budgets x two seeds, plus SAC per seed: every run folder, results.csv,
# table.csv and table.md are written; SAC's scores average 1; a rerun runs nothing and leaves the
# table unchanged; a run whose summary is removed is rerun alone to the same result; bad
# arguments (the sweep's and a run's) exit 2 with one line.  With gnuplot: the score and curve plots.
set -euo pipefail
sweep=$1 fs=$2 ckpt=$3 work=$4
fail() { echo "sweep_smoke: $*" >&2; exit 1; }
rm -rf "$work"
mkdir -p "$work"
plot=(--no-plot)
command -v gnuplot >/dev/null 2>&1 && plot=()
# shellcheck disable=SC2054  # the commas are the sweep's list syntax
args=(--env point_mass --methods fewshot,pebble --queries 2,4 --seeds 1,2 --jobs 2 --nice 0 --bin "$fs"
      --pretrained "$ckpt" --out "$work/s")
runs=(-- --reward-hidden 16 --ensemble 2 --steps 80 --warmup 10 --session-every 20 --per-session 2 --eval-every 40
      --eval-episodes 2 --episode-steps 20 --sac-hidden 8 --batch-size 8 --checkpoint-every 0)
"$sweep" "${args[@]}" "${plot[@]}" "${runs[@]}" > "$work/first.txt" 2>&1 || { cat "$work/first.txt"; fail "first sweep failed"; }
grep -q "10 runs, 0 finished before, 10 to run" "$work/first.txt" || { cat "$work/first.txt"; fail "unexpected plan"; }
python3 - "$work/s" <<'PY'
import csv, json, math, os, sys
d = sys.argv[1]
rows = list(csv.DictReader(open(os.path.join(d, "results.csv"))))
assert len(rows) == 10, len(rows)
for r in rows:
    s = json.load(open(os.path.join(d, "runs", r["run"], "summary.json")))
    assert s["method"] == r["method"], (s["method"], r)
    want = 0 if r["method"] == "sac" else int(r["queries"])
    assert s["queries_asked"] == want, (s["queries_asked"], r)
    assert math.isfinite(float(r["score"])) and math.isfinite(float(r["random_return"])), r
sac = [float(r["score"]) for r in rows if r["method"] == "sac"]
assert abs(sum(sac) / len(sac) - 1.0) < 1e-4, sac
table = list(csv.DictReader(open(os.path.join(d, "table.csv"))))
keys = sorted((t["method"], int(t["queries"])) for t in table)
assert keys == [("fewshot", 2), ("fewshot", 4), ("pebble", 2), ("pebble", 4), ("sac", 0)], keys
for t in table:
    assert t["seeds"] == "2" and float(t["return_ci95"]) >= 0.0, t
md = open(os.path.join(d, "table.md")).read()
assert "| fewshot | 4 | 2 |" in md and "| sac | 0 | 2 |" in md, md
PY
if [ ${#plot[@]} -eq 0 ]; then
  for f in score.png curves-q2.png curves-q4.png; do [ -s "$work/s/$f" ] || fail "no $f"; done
fi
cp "$work/s/results.csv" "$work/results.first.csv"
"$sweep" "${args[@]}" --no-plot "${runs[@]}" > "$work/second.txt" 2>&1 || { cat "$work/second.txt"; fail "rerun failed"; }
grep -q "10 runs, 10 finished before, 0 to run" "$work/second.txt" || { cat "$work/second.txt"; fail "rerun ran again"; }
rm "$work/s/runs/pebble-q4-s2/summary.json"
"$sweep" "${args[@]}" --no-plot "${runs[@]}" > "$work/third.txt" 2>&1 || { cat "$work/third.txt"; fail "resume failed"; }
grep -q "10 runs, 9 finished before, 1 to run" "$work/third.txt" || { cat "$work/third.txt"; fail "resume plan"; }
# Same results apart from the wall time.
cut -d, -f1-10 "$work/results.first.csv" > "$work/a.csv"
cut -d, -f1-10 "$work/s/results.csv" > "$work/b.csv"
cmp -s "$work/a.csv" "$work/b.csv" || { diff "$work/a.csv" "$work/b.csv" >&2; fail "the resumed run differs"; }
# Bad arguments of the sweep, and of fewshot_pbrl (the first run refused stops the sweep).
for bad in "--jobs 0:--jobs: expected >= 1" "--methods dagger:--methods: expected names" \
           "--seeds 1,x:--seeds: expected comma-separated integers" "-- --jobs 3:--jobs after" \
           "-- --seed 3:--seed after" "--methods pebble --seeds 1,2,3 -- --teacher bob:--teacher"; do
  flags=${bad%%:*} want=${bad#*:}
  set +e
  # shellcheck disable=SC2086
  msg=$("$sweep" --env point_mass --out "$work/bad" --bin "$fs" $flags 2>&1 >/dev/null)
  rc=$?
  set -e
  [ $rc -eq 2 ] || fail "$flags: exit $rc, expected 2"
  [ "$(printf '%s\n' "$msg" | wc -l)" -eq 1 ] || fail "$flags: expected one line, got: $msg"
  case "$msg" in *"$want"*) ;; *) fail "$flags: unexpected message: $msg" ;; esac
done
[ ! -e "$work/bad/runs/pebble-qdefault-s3" ] || fail "--teacher bob: the sweep went on after a refused run"
# scripts/plot: no run folder is a bad argument too.
set +e
msg=$("$(dirname "$sweep")/plot" "$work/x.png" 2>&1 >/dev/null)
rc=$?
set -e
if [ $rc -ne 2 ] || [ "$(printf '%s\n' "$msg" | wc -l)" -ne 1 ]; then fail "scripts/plot without runs: exit $rc: $msg"; fi
echo "sweep_smoke: ok"
