#!/usr/bin/env bash
# The demo: generate traffic, check it against the rules, and compare the baseline planner with the
# learned one (the critics shipped in the package). Writes its recording and pictures into out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/stlkit demo --out out/demo "$@"
