#!/usr/bin/env bash
# Downstream on MazeGoal: a high-level policy over the frozen 300k-step maze skills of seeds 0-2 (SEEDS) of METRA
# and of GISD (Equivariant SAC) from docs/results/maze10 (their checkpoints in /work/maze10), trained on goals
# in quadrant 1 only (100k low-level steps, k = 25) and evaluated on every quadrant (64 episodes each, beside
# random-skill and stand-still references). gisd at commit 1b51b8c (worktree /work/wt-mg).
set -u
cd /work/wt-mg
export PYTHONPATH=/work/wt-mg/src OMP_NUM_THREADS=1
D=/work/runs13/maze-goal
mkdir -p $D
for s in ${SEEDS:-0 1 2}; do
  for m in metra gisd-equivariant; do
    a=${m%%-*}
    python -m gisd.cli downstream /work/maze10/$m/maze-$a-seed$s --task maze-goal --goal-quadrant 1 --seed $s --out $D/$m-seed$s --no-progress --resume > $D/$m-seed$s.log 2>&1
    echo "$m seed $s exit $?"
  done
done
echo ALL DONE
