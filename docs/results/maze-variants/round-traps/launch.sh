#!/usr/bin/env bash
# (run at commit 99a8094, when maze-round was the tree in tree.txt; the worktree was /work/wt-round then, the output /work/round)
# The round maze, 4 seeds each of METRA and GISD (Equivariant SAC), 300k env steps, each method's seeds as one
# seed batch on a core of its own; gisd at the commit of the worktree /work/wt-round1.
set -u
cd /work/wt-round1
export PYTHONPATH=/work/wt-round1/src OMP_NUM_THREADS=1
taskset -c 0 python -m gisd.cli sweep --env maze-round --algos metra --seeds 0 1 2 3 --batch-seeds 4 --out /work/round1/metra --workers 1 --threads 1 > /work/round1/metra.log 2>&1 &
taskset -c 1 python -m gisd.cli sweep --env maze-round --algos gisd --seeds 0 1 2 3 --batch-seeds 4 --out /work/round1/gisd-equivariant --workers 1 --threads 1 > /work/round1/gisd.log 2>&1 &
wait
echo ALL DONE
