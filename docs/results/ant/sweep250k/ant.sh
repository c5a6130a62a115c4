#!/usr/bin/env bash
# Ant, 4 seeds x (METRA, GISD) at 250k env steps, one run at a time on one core; gisd at commit 54685db
# (a git worktree at /work/wt-s13). Seed-major, so that each finished seed pair can be committed.
set -u
cd /work/wt-s13
export PYTHONPATH=/work/wt-s13/src OMP_NUM_THREADS=1
for s in 0 1 2 3; do
  python -m gisd.cli sweep --env ant --algos metra gisd --seeds $s --steps 250000 --out /work/runs13/ant --workers 1 --threads 1
done
echo ALL DONE
