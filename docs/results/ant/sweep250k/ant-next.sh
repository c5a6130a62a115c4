#!/usr/bin/env bash
# Continue the Ant sweep (same settings as ant.sh) with the seeds given as arguments, after the sweep
# process WAIT_PID (if any) ends; pinned by the caller with taskset.
set -u
cd /work/wt-s13
export PYTHONPATH=/work/wt-s13/src OMP_NUM_THREADS=1
if [ -n "${WAIT_PID:-}" ]; then while kill -0 $WAIT_PID 2>/dev/null; do sleep 20; done; fi
for s in "$@"; do
  python -m gisd.cli sweep --env ant --algos metra gisd --seeds $s --steps 250000 --out /work/runs13/ant --workers 1 --threads 1
done
echo ALL DONE "$@"
