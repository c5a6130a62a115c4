#!/usr/bin/env bash
# Do bf16 updates learn as fp32 ones do? precision.sh PART, PART one of maze-gisd, maze-metra, ant:
#   maze-gisd / maze-metra: seeds 0-3 of GISD (Equivariant SAC) or METRA on the maze, 300k env steps, in fp32 and
#     in bf16 (--precision), the 4 seeds of each in one process (bit for bit the seeds alone, README: Speed);
#   ant: seed 1 of METRA at the CPU-scale protocol (ant-cpu-metra, 2×512) to 300k env steps in each precision.
# One torch thread. CHECKOUT names the checkout to run (default this one), PY its interpreter, OUT the run folder.
set -u
here="$(cd "$(dirname "$0")" && pwd)"
cd "${CHECKOUT:-$here/../../..}"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
PY=${PY:-.venv/bin/python}
OUT=${OUT:-runs/precision}
PART=${1:?usage: precision.sh maze-gisd|maze-metra|ant}
for p in fp32 bf16; do
  case $PART in
    maze-gisd | maze-metra)
      $PY -m gisd.cli train --env maze --algo "${PART#maze-}" --seeds 0 1 2 3 --steps 300000 --precision $p \
        --out "$OUT/$PART-$p" --set threads=1 --no-progress ;;
    ant)
      $PY -m gisd.cli train --preset ant-cpu-metra --seed 1 --steps 300000 --precision $p \
        --out "$OUT/ant-metra-$p" --set threads=1 --no-progress ;;
    *) echo "unknown part $PART" >&2; exit 2 ;;
  esac || exit $?
done
