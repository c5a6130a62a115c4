#!/usr/bin/env bash
# The 10-seed maze sweep: METRA, GISD (Equivariant SAC), GISD (PE-SAC), GISD with trivial,rot1 skills; 300k env
# steps each, one core per run, two runs at a time; gisd at the commit of the worktree /work/wt-sweep.
set -u
cd /work/wt-sweep
export PYTHONPATH=/work/wt-sweep/src
for seeds in "0 1 2 3 4" "5 6 7 8 9"; do
  python -m gisd.cli sweep --env maze --algos metra --seeds $seeds --out /work/maze10/metra --workers 2 --threads 1
  python -m gisd.cli sweep --env maze --algos gisd --seeds $seeds --out /work/maze10/gisd-equivariant --workers 2 --threads 1
  python -m gisd.cli sweep --env maze --algos gisd --policy partial --seeds $seeds --out /work/maze10/gisd-partial --workers 2 --threads 1
  python -m gisd.cli sweep --env maze --algos gisd --irreps trivial,rot1 --seeds $seeds --out /work/maze10/gisd-trivial-rot1 --workers 2 --threads 1
done
echo ALL DONE
