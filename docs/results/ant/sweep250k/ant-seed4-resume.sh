#!/usr/bin/env bash
# Ant seed 4 of METRA (core 0) and of GISD (core 1), 250k env steps, gisd at 54685db (worktree /work/wt-s13),
# resumed from their checkpoints at 75,200 steps (the same sweep command: a sweep run again resumes its runs).
set -u
cd /work/wt-s13
export PYTHONPATH=/work/wt-s13/src OMP_NUM_THREADS=1
taskset -c 0 python -m gisd.cli sweep --env ant --algos metra --seeds 4 --steps 250000 --out /work/runs13/ant --workers 1 --threads 1 > /work/runs13/ant-metra-s4b.log 2>&1 &
taskset -c 1 python -m gisd.cli sweep --env ant --algos gisd --seeds 4 --steps 250000 --out /work/runs13/ant --workers 1 --threads 1 > /work/runs13/ant-gisd-s4b.log 2>&1 &
wait
echo ALL DONE
