#!/usr/bin/env bash
# The trap maze, 4 seeds each of METRA and GISD (Equivariant SAC), 300k env steps, each method's seeds as one
# seed batch on a core of its own; gisd at the commit of the worktree /work/wt-trap.
set -u
cd /work/wt-trap
export PYTHONPATH=/work/wt-trap/src OMP_NUM_THREADS=1
python -m gisd.cli sweep --env maze-traps --algos metra --seeds 0 1 2 3 --batch-seeds 4 --out /work/traps/metra --workers 1 --threads 1 > /work/traps/metra.log 2>&1 &
python -m gisd.cli sweep --env maze-traps --algos gisd --seeds 0 1 2 3 --batch-seeds 4 --out /work/traps/gisd-equivariant --workers 1 --threads 1 > /work/traps/gisd.log 2>&1 &
wait
echo ALL DONE
