#!/usr/bin/env bash
# Ant: evaluation, orbit consistency, downstream AntMultiGoals (goals everywhere, and the one-quadrant
# transfer test), and the Fourier-skill figure, on the final checkpoints of the runs; then the coverage
# curves and the committed copies under docs/results/ant/.
set -x
results=$(cd "$(dirname "$0")" && pwd)
cd /work/runs
for run in ant-metra-s0 ant-gisd-s0 ant-gisd-orbit-s0; do
  fig=""; case $run in ant-gisd*) fig=--fourier-figure;; esac
  rm -rf $run/eval $run/downstream-multigoal $run/downstream-multigoal-q1
  gisd eval $run --orbit --horizon 50 --orbit-skills 4 --json > $run/eval-summary.json
  gisd downstream $run --task ant-multigoal --steps 100000 --out $run/downstream-multigoal --no-progress $fig
  gisd downstream $run --task ant-multigoal --steps 100000 --goal-quadrant 1 --out $run/downstream-multigoal-q1 --no-progress
  mkdir -p $results/$run
  cp $run/config.json $run/metrics.csv $run/skills.png $run/eval-summary.json $results/$run/
  rm -rf $results/$run/eval $results/$run/downstream-multigoal $results/$run/downstream-multigoal-q1
  cp -r $run/eval $results/$run/eval
  for d in downstream-multigoal downstream-multigoal-q1; do
    mkdir -p $results/$run/$d
    cp $run/$d/config.json $run/$d/metrics.csv $run/$d/transfer.json $results/$run/$d/
    [ -f $run/$d/fourier_skills.png ] && cp $run/$d/fourier_skills.png $results/$run/$d/
  done
done
runs="ant-metra-s0 ant-gisd-s0 ant-gisd-orbit-s0"
python $results/plot_runs.py $runs --out $results/coverage.png
python $results/plot_runs.py $runs --metrics downstream-multigoal/metrics.csv --column return --ylabel "return (AntMultiGoals)" --out $results/downstream_multigoal.png
