#!/usr/bin/env bash
# MazeGoal control seeds 3-5: retrain maze10's GISD skills (seeds 3-5) at cc453bb, then the plain high level at 1b51b8c.
set -u
while pgrep -f "explore/rr-s0" >/dev/null; do sleep 5; done
export OMP_NUM_THREADS=1
cd /work/wt-sweep
PYTHONPATH=/work/wt-sweep/src taskset -c 0 python -m gisd.cli sweep --env maze --algos gisd --seeds 3 4 5 --out /work/maze10/gisd-equivariant --workers 1 --threads 1 > /work/explore/maze10-retrain.log 2>&1
echo "retrain exit $?"
D=/work/runs13/maze-goal; mkdir -p $D
cd /work/wt-mg
for s in 3 4 5; do
  PYTHONPATH=/work/wt-mg/src taskset -c 0 python -m gisd.cli downstream /work/maze10/gisd-equivariant/maze-gisd-seed$s --task maze-goal --goal-quadrant 1 --high-level plain --seed $s --out $D/gisd-plain-high-level-seed$s --no-progress --resume > $D/gisd-plain-high-level-seed$s.log 2>&1
  echo "gisd skills, plain high level, seed $s exit $?"
done
echo ALL DONE
