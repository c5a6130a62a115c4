#!/usr/bin/env bash
# Installs everything the tests need on a fresh machine with only Python, then runs the suite: system libraries
# for headless rendering, then gisd with its test, Ray, W&B, video, docs and packaging extras in the project's
# venv (scripts/setup.sh: .venv, created or reused), then ruff's format and lint checks, the documentation
# site's strict build (into site/), the package check (scripts/check-package.sh: the wheel built, installed and
# run outside the checkout, 1.5-2.5 minutes on 2 cores) and pytest (one worker per core, up to 4:
# pytest-xdist), all from that venv.
#   CPU machines: torch==2.13.0 is the CPU build. For a CUDA machine see the README (Install).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-system-deps.sh
bash scripts/setup.sh test,ray,wandb,video,docs,packaging
python="${VENV:-.venv}/bin/python"
"$python" -m ruff format --check src tests benchmarks scripts examples
"$python" -m ruff check src tests benchmarks scripts examples
NO_MKDOCS_2_WARNING=1 "$python" -m mkdocs build --strict --quiet
bash scripts/check-package.sh
exec "$python" -m pytest -q -n auto --maxprocesses 4 "$@"
