#!/usr/bin/env bash
# Install the toolkit into .venv and run the main job on the bundled data.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install -q -e . 2>&1 | grep -v -E '^(WARNING: Location|  )' || true
.venv/bin/rollers run data/demo/experiment.toml --out out/demo
