#!/usr/bin/env bash
# The control of the MazeGoal transfer test: GISD's skills (seeds 0-2) under a plain high-level SAC
# (--high-level plain), trained on quadrant 1 like the others. gisd at commit 1b51b8c (worktree /work/wt-mg).
set -u
cd /work/wt-mg
export PYTHONPATH=/work/wt-mg/src OMP_NUM_THREADS=1
D=/work/runs13/maze-goal
for s in 0 1 2; do
  python -m gisd.cli downstream /work/maze10/gisd-equivariant/maze-gisd-seed$s --task maze-goal --goal-quadrant 1 --high-level plain --seed $s --out $D/gisd-plain-high-level-seed$s --no-progress --resume > $D/gisd-plain-high-level-seed$s.log 2>&1
  echo "gisd skills, plain high level, seed $s exit $?"
done
echo ALL DONE
