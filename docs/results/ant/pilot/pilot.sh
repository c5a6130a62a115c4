#!/usr/bin/env bash
# METRA on Ant, seed 0, as its code runs it apart from the width; gisd at commit e841686 (a worktree), one
# torch thread each, the two widths side by side.
set -u
cd "$(dirname "$0")/../../../.."
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
W=$1; STEPS=$2; shift 2
exec .venv/bin/gisd train --preset ant-metra --seed 0 --steps $STEPS --out ${OUT:-runs/ant-pilot}/metra-w$W-seed0 \
  --set hidden=$W,$W threads=1 --no-progress "$@"
