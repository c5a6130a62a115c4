#!/usr/bin/env bash
# State Quadruped, 4 seeds x (METRA, GISD with Equivariant SAC and trivial+flip x2 skills) at 200k env steps,
# each method's 4 seeds batched in one process on one core; gisd at commit 54685db (worktree /work/wt-s13).
set -u
cd /work/wt-s13
export PYTHONPATH=/work/wt-s13/src OMP_NUM_THREADS=1
for a in metra gisd; do
  python -m gisd.cli sweep --env quadruped-state --algos $a --seeds 0 1 2 3 --batch-seeds 4 --steps 200000 --set eval_every=25 --out /work/runs13/quadruped --workers 1 --threads 1
done
echo ALL DONE
