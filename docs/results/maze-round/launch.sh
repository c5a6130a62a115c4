#!/usr/bin/env bash
# The round maze, 4 seeds each of METRA and GISD (Equivariant SAC), 300k env steps, each method's seeds as one
# seed batch on a core of its own; gisd at the commit of the worktree /work/wt-round2.
set -u
cd /work/wt-round2
export PYTHONPATH=/work/wt-round2/src OMP_NUM_THREADS=1
python -m gisd.cli sweep --env maze-round --algos metra --seeds 0 1 2 3 --batch-seeds 4 --out /work/round2/metra --workers 1 --threads 1 > /work/round2/metra.log 2>&1 &
python -m gisd.cli sweep --env maze-round --algos gisd --seeds 0 1 2 3 --batch-seeds 4 --out /work/round2/gisd-equivariant --workers 1 --threads 1 > /work/round2/gisd.log 2>&1 &
wait
echo ALL DONE
