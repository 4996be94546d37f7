#!/usr/bin/env bash
# `make demo`: the main job on the simulated Crazyflie, end to end.
set -euo pipefail
VENV=${1:-.venv}
CFRL="$VENV/bin/cfrl"
OUT=${CFRL_DEMO_OUT:-flight_logs/demo}
mkdir -p "$OUT"

echo "== cfrl sim fly helix: the report's helix in the closed-loop simulation (pybullet)"
"$CFRL" sim fly helix --gains firmware --plot "$OUT/sim_helix.png"
