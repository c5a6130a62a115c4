#!/usr/bin/env bash
# The maze at 300k env steps, METRA and GISD, seed 0: gisd at commit 64a4ebb (a worktree), one torch thread each.
cd /work/wt-maze
export PYTHONPATH=/work/wt-maze/src OMP_NUM_THREADS=1
for algo in metra gisd; do
  python -m gisd.cli train --preset maze-$algo --seed 0 --out /work/maze-runs/maze-$algo-s0 --no-progress --set threads=1 ${RESUME:-} > /work/maze-runs/maze-$algo-s0.log 2>&1 &
done
wait
