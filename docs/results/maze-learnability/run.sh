#!/usr/bin/env bash
# usage: run.sh NAME SEED [--set ...]
set -u
name=$1; seed=$2; shift 2
cd /work/wt-head
PYTHONPATH=/work/wt-head/src OMP_NUM_THREADS=1 taskset -c 0 python -m gisd.cli train --no-progress --seed $seed --out /work/explore/$name-s$seed "$@" > /work/explore/$name-s$seed.log 2>&1
python - /work/explore/$name-s$seed <<'PY'
import csv,sys
rows=[r for r in csv.DictReader(open(sys.argv[1]+'/metrics.csv')) if r['coverage']]
cov=[int(r['coverage']) for r in rows]; de=[int(r['dead_ends']) for r in rows]
print(sys.argv[1].split('/')[-1], 'final', cov[-1], 'de', de[-1], 'max', max(cov), 'last5', cov[-5:], 'wall', [r for r in csv.DictReader(open(sys.argv[1]+'/metrics.csv'))][-1]['wall_time'])
PY
