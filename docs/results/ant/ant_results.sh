#!/usr/bin/env bash
# Ant: evaluation, orbit consistency, downstream AntMultiGoals (goals everywhere, and the one-quadrant
# transfer test), and the Fourier-skill figure, on the final checkpoints of the two runs.
set -x
cd /work/runs
for algo in metra gisd; do
  run=ant-$algo-s0
  fig=""; [ $algo = gisd ] && fig=--fourier-figure
  gisd eval $run --orbit --horizon 50 --orbit-skills 4 --json > $run/eval-summary.json
  gisd downstream $run --task ant-multigoal --steps 24000 --out $run/downstream-multigoal --no-progress $fig
  gisd downstream $run --task ant-multigoal --steps 24000 --goal-quadrant 1 --out $run/downstream-multigoal-q1 --no-progress
done
