#!/usr/bin/env bash
# One run of the CPU-scale Ant sweep (2×512 hidden units, 2M env steps): sweep.sh PRESET SEED [more train args]
# with PRESET one of ant-cpu-metra, ant-cpu-gisd, ant-cpu-gisd-paper. The runs were made from a checkout of
# commit 61e1a2d with its own .venv (CHECKOUT names it; default: this checkout), one torch thread each, two
# side by side on a 2-core machine. Seeds 1-5: seed 0 is METRA's pilot, which chose the protocol.
set -u
here="$(cd "$(dirname "$0")" && pwd)"
cd "${CHECKOUT:-$here/../../../..}"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
PRESET=$1; SEED=$2; shift 2
exec .venv/bin/gisd train --preset "$PRESET" --seed "$SEED" --out "${OUT:-runs/ant-sweep2m}/$PRESET-seed$SEED" \
  --set threads=1 --no-progress "$@"
