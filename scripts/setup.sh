#!/usr/bin/env bash
# Creates the project's virtual environment, .venv in the checkout, and installs gisd into it (editable) with
# torch's CPU build. A distribution's own Python (Debian, Ubuntu: PEP 668) refuses pip installs outside a venv.
#   bash scripts/setup.sh            gisd and what it needs; then .venv/bin/gisd train
#   bash scripts/setup.sh test,ray   with extras of pyproject.toml (scripts/test.sh asks for these)
# An existing .venv is reused. PYTHON names the interpreter (default python3), VENV the folder (default .venv).
# For a CUDA build of torch see the README (Install): it goes into the same .venv.
set -euo pipefail
cd "$(dirname "$0")/.."

python="${PYTHON:-python3}"
venv="${VENV:-.venv}"
spec="."
if [ -n "${1:-}" ]; then spec=".[$1]"; fi

if [ -e "$venv" ] && [ ! -f "$venv/pyvenv.cfg" ]; then
  echo "setup: $venv exists and is not a virtual environment; move it away or set VENV" >&2
  exit 2
fi

if [ ! -x "$venv/bin/python" ]; then
  if ! command -v "$python" >/dev/null 2>&1; then
    echo "setup: no $python; install Python 3.10 or newer, or name one with PYTHON=" >&2
    exit 2
  fi
  # Debian and Ubuntu ship venv's pip bootstrap, ensurepip, in a package of their own
  if ! "$python" -c "import ensurepip" 2>/dev/null; then
    package="$("$python" -c 'import sys; print(f"python3.{sys.version_info[1]}-venv")')"
    if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
      echo "setup: installing $package (venv's ensurepip)"
      log="$(mktemp)"
      trap 'rm -f "$log"' EXIT
      if ! { env DEBIAN_FRONTEND=noninteractive apt-get update -qq &&
             env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "$package"; } >"$log" 2>&1; then
        cat "$log" >&2
        echo "setup: apt-get install $package failed" >&2
        exit 1
      fi
    else
      echo "setup: $python has no ensurepip, which venv needs; install it, then run this script again:" >&2
      echo "  sudo apt-get install $package" >&2
      exit 2
    fi
  fi
  "$python" -m venv --clear "$venv"  # --clear: a venv left without pip by an interrupted run is made anew
fi

"$venv/bin/python" -m pip install -q "torch==2.13.0" -e "$spec"
