#!/usr/bin/env bash
# The round maze at 4x the budget: 4 seeds each of METRA and GISD (Equivariant SAC), 1.2M env steps (all of them
# buffered), each method's seeds as one seed batch on a core of its own; gisd at the commit of /work/wt-round2.
set -u
cd /work/wt-round2
export PYTHONPATH=/work/wt-round2/src OMP_NUM_THREADS=1
for algo in metra gisd; do
  python -m gisd.cli sweep --env maze-round --algos $algo --seeds 0 1 2 3 --batch-seeds 4 --steps 1200000 \
    --set buffer_size=1200000 --out /work/round2x/$algo --workers 1 --threads 1 > /work/round2x/$algo.log 2>&1 &
done
wait
echo ALL DONE
