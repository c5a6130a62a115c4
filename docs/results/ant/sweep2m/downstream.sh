#!/usr/bin/env bash
# After a sweep run: downstream.sh RUN_FOLDER. On its final checkpoint, the orbit consistency and the skill
# set's asymmetry (gisd eval --orbit), and AntMultiGoals twice, each 100k low-level steps, K = 25, seed = the
# run's: goals everywhere, and goals in quadrant 1 only (the quadrant transfer test); transfer.json holds every
# quadrant's return beside a random-skill and a stand-still reference on the same episodes. One thread. Run
# from a checkout (CHECKOUT, default this one) at the sweep's commit.
set -u
here="$(cd "$(dirname "$0")" && pwd)"
RUN=$(cd "$1" && pwd)
cd "${CHECKOUT:-$here/../../../..}"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
seed=$(.venv/bin/python -c "import json,sys; print(json.load(open(sys.argv[1]))['seed'])" "$RUN/config.json")
.venv/bin/gisd eval "$RUN" --orbit --json > "$RUN/eval-summary.json" || exit $?
for q in all 1; do
  out="$RUN/downstream-multigoal"; [ "$q" = all ] || out="$out-q$q"
  .venv/bin/gisd downstream "$RUN" --task ant-multigoal --steps 100000 --goal-quadrant $q --seed "$seed" \
    --out "$out" --resume --no-progress || exit $?
done
