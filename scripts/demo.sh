#!/usr/bin/env bash
# The demo: check the shipped example rules and evaluate a formula over example signals.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=.venv/bin
echo "== stlkit parse examples/speed.stl (core language)"
$bin/stlkit parse --core examples/speed.stl
echo
echo "== stlkit eval over examples/signals.csv"
$bin/stlkit eval "G[0, 1](speed < 33) & (gap < 10 -> F[0, 1](accel < 0))" examples/signals.csv --dt 0.1 | head -15
