#!/usr/bin/env bash
# Installs everything the tests need on a fresh machine with only Python, then runs the suite.
#   CPU machines: torch==2.13.0 is the CPU build. For a CUDA machine see the README (GPU install).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-system-deps.sh
python -m pip install -q "torch==2.13.0" -e ".[test,ray]"
python -m ruff format --check src tests benchmarks scripts examples
python -m ruff check src tests benchmarks scripts examples
exec python -m pytest -q "$@"
