#!/usr/bin/env bash
# The whole suite as a user's busy machine runs it (issue 23): .ci/run started as a background job with
# SIGINT ignored (as `cmd &`, nohup and some CI runners start it), beside N CPU-bound processes (default 2).
#   bash scripts/suite_under_load.sh [N] [LOG]      # prints the exit status and the wall time
set -u
cd "$(dirname "$0")/.."
n=${1:-2}
log=${2:-suite_under_load.log}
hogs=()
for _ in $(seq "$n"); do
    python3 -c "while True: pass" &
    hogs+=($!)
done
trap 'kill "${hogs[@]}" 2>/dev/null' EXIT
start=$(date +%s)
bash -c 'trap "" INT; bash .ci/run' > "$log" 2>&1 &
wait $!
rc=$?
echo "exit status $rc, $(( $(date +%s) - start )) s wall, beside $n CPU-bound processes; log: $log"
exit $rc
