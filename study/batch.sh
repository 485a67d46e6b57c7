#!/usr/bin/env bash
# study/batch.sh: lines "NAME METHOD SEED [flags]" on stdin (env vars CKPT/SE/... inline as VAR=x prefix allowed via 'env'), 2 at a time
cd "$(dirname "$0")"
xargs -P 2 -L 1 sh -c 'n=$1; shift; ./run.sh "$n" "$@" > runs/$n.res 2>&1; cat runs/$n.res' sh
