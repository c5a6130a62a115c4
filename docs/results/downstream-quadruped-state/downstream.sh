#!/usr/bin/env bash
# Downstream on the state Quadruped: a high-level policy over the frozen 200k-step skills of seeds 0-2 of
# each method (quadruped-state-goal, 100k low-level steps, the command's defaults: k = 25, goals everywhere,
# 64 transfer episodes per quadrant with random-skill and stand-still references); GISD's also draws the
# Fourier-skill figure over 64 mirrored goal pairs. gisd at commit 54685db (worktree /work/wt-s13).
set -u
cd /work/wt-s13
export PYTHONPATH=/work/wt-s13/src OMP_NUM_THREADS=1
Q=/work/runs13/quadruped; D=/work/runs13/downstream
mkdir -p $D
for a in metra gisd; do
  for s in 0 1 2; do
    run=$Q/quadruped-state-$a-seed$s
    while [ ! -f $run/done.json ]; do sleep 30; done
    extra=""; [ $a = gisd ] && extra="--fourier-figure"
    python -m gisd.cli downstream $run --task quadruped-state-goal --seed $s --out $D/$a-seed$s --no-progress --resume $extra > $D/$a-seed$s.log 2>&1
    echo "$a seed $s exit $?"
  done
done
echo ALL DONE
