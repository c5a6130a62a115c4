#!/usr/bin/env bash
# The arena presets' init, looked at again after METRA's two details: 20k steps, seeds 0 and 1 batched,
# one thread; gisd at commit e841686 (a worktree at that commit, its own .venv). The four variants ran one
# after another, beside two Ant runs and other work on the 2-core machine.
set -u
cd "$(dirname "$0")/../../.."
mkdir -p "${OUT:-runs/arena-init}"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for algo in metra gisd; do
  for variant in "torch-head0.1:init=torch" "xavier-head0.1:init=xavier" "torch-head1:init=torch policy_head_scale=1" "xavier-head1:init=xavier policy_head_scale=1"; do
    name=${variant%%:*}; sets=${variant#*:}
    ${GISD:-.venv/bin/gisd} train --preset arena-$algo --seeds 0 1 --steps 20000 --out ${OUT:-runs/arena-init}/$algo-$name \
      --set $sets eval_every=25 checkpoint_every=25 threads=1 --no-progress > ${OUT:-runs/arena-init}/$algo-$name.log 2>&1
  done
done
echo ALL DONE
