#!/usr/bin/env bash
# Installs everything the tests need on a fresh machine with only Python, then runs the suite: system libraries
# for headless rendering, then gisd with its test and Ray extras in the project's venv (scripts/setup.sh: .venv,
# created or reused), then ruff's format and lint checks and pytest (one worker per core, up to 4: pytest-xdist),
# all from that venv.
#   CPU machines: torch==2.13.0 is the CPU build. For a CUDA machine see the README (Install).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-system-deps.sh
bash scripts/setup.sh test,ray
python="${VENV:-.venv}/bin/python"
"$python" -m ruff format --check src tests benchmarks scripts examples
"$python" -m ruff check src tests benchmarks scripts examples
exec "$python" -m pytest -q -n auto --maxprocesses 4 "$@"
