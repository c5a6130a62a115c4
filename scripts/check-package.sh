#!/usr/bin/env bash
# Checks the package others install: `python -m build` makes an sdist and, from it, a wheel; `twine check`
# passes on both; the wheel installs into a fresh venv outside the checkout, where `gisd train --steps 1600`
# and `gisd check-symmetry --env ant` run (so the package data travels inside the wheel, and the wheel's
# declared dependencies are enough: nothing comes from the checkout's venv).
#   bash scripts/check-package.sh            needs .venv with the packaging extra (scripts/test.sh installs it)
# torch==2.13.0 is named so that pip takes the CPU build, as scripts/setup.sh does, not the default CUDA wheel.
set -euo pipefail
unset PYTHONPATH  # a path into a checkout would let the fresh venv import gisd (or pip find it) without the wheel
cd "$(dirname "$0")/.."
. scripts/python.sh
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
log="$work/log"
step() {  # run a step quietly; on failure show what it said
  if ! "$@" >"$log" 2>&1; then
    cat "$log" >&2
    echo "check-package: failed: $*" >&2
    exit 1
  fi
}
step "$python" -m build --outdir "$work/dist" .
step "$python" -m twine check --strict "$work"/dist/*
step "$python" -m venv "$work/venv"
step "$work/venv/bin/python" -m pip install "torch==2.13.0" "$work"/dist/gisd-*.whl
cd "$work"  # outside the checkout: only the installed wheel can be imported
installed="$(venv/bin/python -c 'import gisd, os; print(os.path.dirname(gisd.__file__))')"
case "$installed" in
  "$work"/venv/*) ;;
  *) echo "check-package: gisd was imported from $installed, not from the wheel" >&2; exit 1 ;;
esac
step venv/bin/gisd train --steps 1600 --out run --no-progress
test -f run/skills.png -a -f run/metrics.csv
step venv/bin/gisd check-symmetry --env ant
echo "check-package: $(basename "$work"/dist/*.whl) and its sdist pass twine check; installed outside the checkout, gisd train and gisd check-symmetry --env ant run"
