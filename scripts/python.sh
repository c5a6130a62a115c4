# Sourced by the scripts that run Python: sets $python to the project venv's interpreter (VENV, default .venv)
# with gisd installed, or stops the script (exit 2) saying how to set it up. Without this a script run outside
# the activated venv would stop in a traceback (ModuleNotFoundError: No module named 'gisd').
python="${VENV:-.venv}/bin/python"
if [ ! -x "$python" ]; then
  echo "$(basename "$0"): no virtual environment at ${VENV:-.venv}; set it up first: bash scripts/setup.sh" >&2
  exit 2
fi
if ! "$python" -c "import gisd" 2>/dev/null; then
  echo "$(basename "$0"): gisd is not installed in ${VENV:-.venv}; install it: bash scripts/setup.sh" >&2
  exit 2
fi
