#!/usr/bin/env bash
# Install the toolkit with its test extras into .venv, lint (ruff check and ruff format
# --check), and run the default test suite.
# Extra arguments go to pytest (e.g. `bash scripts/test.sh -m slow` for the long physics runs).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
.venv/bin/python -m pip install -q -e '.[test]' 2>&1 | grep -v -E '^(WARNING: Location|  )' || true
# The report test renders HTML in headless Chromium (Debian's package); install it when we can.
if ! command -v chromium >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) >/dev/null 2>&1 \
    || echo "note: could not install chromium; the browser test will be skipped"
fi
.venv/bin/python -c "import rollers.analysis, rollers.lattice, rollers.simulate, rollers.tracking, rollers.cli" # install check
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/python -m pytest "$@"
