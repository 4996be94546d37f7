#!/usr/bin/env bash
# `make demo`: the main job on the simulated Crazyflie, end to end, through the real cflib.
set -euo pipefail
VENV=${1:-.venv}
CFRL="$VENV/bin/cfrl"
OUT=${CFRL_DEMO_OUT:-flight_logs/demo}
mkdir -p "$OUT"
# the simulated drone's EEPROM lives beside the demo's logs, so the demo leaves nothing else behind;
# the demo owns its logs, so a second run replaces them (--overwrite)
export CFRL_SIM_EEPROM="$OUT/sim_eeprom.json"
rm -f "$CFRL_SIM_EEPROM"

step() { printf '\n\033[1m== %s\033[0m\n' "$*"; }

step "cfrl sim fly helix: the report's helix in the closed-loop simulation (pybullet, no link)"
"$CFRL" sim fly helix --gains v1 --plot "$OUT/sim_helix.png"

step "cfrl connect: the simulated Crazyflie at sim://, through cflib"
"$CFRL" connect --uri "sim://?deck=lighthouse"

step "cfrl params push v1 --persist: the TD3-tuned gain set, verified and stored in EEPROM"
"$CFRL" params push v1 --persist --uri "sim://?deck=lighthouse"

step "cfrl fly helix --deck lighthouse --log: flies the stored v1 gains"
"$CFRL" fly helix --deck lighthouse --overwrite --log "$OUT/helix_v1_lighthouse.mcap"

step "cfrl fly helix --deck lighthouse --uploaded --log: the same v1 helix, flown by the drone from its trajectory memory"
"$CFRL" fly helix --deck lighthouse --uploaded --overwrite --log "$OUT/helix_v1_uploaded.mcap"

step "cfrl fly helix --deck lighthouse --gains firmware --log: the firmware defaults, for comparison"
"$CFRL" fly helix --deck lighthouse --gains firmware --overwrite --log "$OUT/helix_firmware_lighthouse.mcap"

step "cfrl fly helix --deck flow --log: the Flow deck's relative estimate drifts"
"$CFRL" fly helix --deck flow --gains firmware --overwrite --log "$OUT/helix_firmware_flow.mcap"

if [ -d policies/hover/v1 ]; then
  step "cfrl hover --policy v1 --log: the learned closed-loop hover policy flies the drone to [0, 0, 1]"
  "$CFRL" hover --policy v1 --uri "sim://?deck=lighthouse" --tolerance 0.1 --overwrite --log "$OUT/hover_v1.mcap"
fi

if [ -d policies/hover/v5 ]; then
  step "cfrl hover --policy v5 --log: the low-level rates policy (thrust and body rates through the firmware's PID rate loop)"
  "$CFRL" hover --policy v5 --uri "sim://?deck=lighthouse" --tolerance 0.1 --overwrite --log "$OUT/hover_v5_rates.mcap"
fi

step "cfrl params reset: gains back to the firmware defaults, EEPROM cleared"
"$CFRL" params reset --uri "sim://?deck=lighthouse"

step "cfrl compare-logs: which flight tracked best?"
"$CFRL" compare-logs "$OUT/helix_v1_lighthouse.mcap" "$OUT/helix_v1_uploaded.mcap" \
  "$OUT/helix_firmware_lighthouse.mcap" "$OUT/helix_firmware_flow.mcap" --plot "$OUT/compare.png"

printf '\nlogs and plots in %s\n' "$OUT"
