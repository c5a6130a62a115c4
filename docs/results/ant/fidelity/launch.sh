#!/usr/bin/env bash
# The Ant runs of docs/results/ant/README.md: gisd at commit f87fc12 (a git worktree at /work/wt-ant),
# five runs side by side on the 2-core machine, one torch thread each; RESUME=--resume continues them.
cd /work/wt-ant
export PYTHONPATH=/work/wt-ant/src OMP_NUM_THREADS=1
R=/work/ant-runs
run() { name=$1; shift; nice -n 5 python -m gisd.cli train "$@" --steps 300000 --out $R/$name --no-progress >> $R/$name.log 2>&1; echo "exit $?" >> $R/$name.log; }
RES=${RESUME:-}
run gisd-paper-s0   --preset ant-gisd-paper --seed 0 --set threads=1 $RES &
run gisd-paper-s1   --preset ant-gisd-paper --seed 1 --set threads=1 $RES &
run metra-nonorm-s0 --preset ant-metra --seed 0 --set normalize_obs=none threads=1 $RES &
run gisd-eq-nonorm-s0 --preset ant-gisd-paper --policy equivariant --seed 0 --set threads=1 $RES &
run metra-preset-s0 --preset ant-metra --seed 0 --set threads=1 $RES &
wait
