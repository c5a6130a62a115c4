#!/usr/bin/env bash
# Retrains the committed short run in docs/results/reproduce/ (CPU, one thread) and checks that its metrics
# are bit-identical, timing columns aside: exit 0 and "bit-identical", or 1 and the first differing cell.
#   bash scripts/reproduce.sh            check
#   bash scripts/reproduce.sh --update   regenerate the committed result with the installed code
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/python.sh
exec "$python" scripts/reproduce.py "$@"
