#!/usr/bin/env bash
# The lab workflow, end to end on a lab's own real flights, each step's figure printed:
#
#   1. calibrate a model of the lab's Crazyflie on its real flights (cfrl sim calibrate)
#   2. trim the controllers' feed-forward to it               (cfrl gains trim)
#   3. tune the Mellinger on it, starting from that trim      (cfrl tune --sim --model)
#   4. train a hover policy on it: closed-loop (and rates)    (cfrl train hover --model)
#   5. fly the helix and the policies on sim://?model=…       (cfrl fly helix, cfrl hover)
#
# Usage: scripts/lab_workflow.sh [--name NAME] [--holdout CSV] [--seed N] [--rates] [FLIGHT.csv ...]
#   --rates      also train and fly a rates policy (off by default: the recipe that holds the
#                calibrated CF2.1, 4.5 M steps, takes about 13 minutes on 2 cores, past the
#                workflow's 15-minute budget with the rest; see docs/lab-cf21.md)
#   FLIGHT.csv   NanoBench-format flights to fit (default: the shared Crazyflie 2.1 flights,
#                the fast helix held out)
#   --holdout    a flight judged but not fitted (default with the shared flights: the fast helix)
#   --name       the model's name (default lab-cf21)
# Everything is written under $CFRL_POLICIES (default: a fresh folder under /tmp, printed), so
# the repository's shipped policies/ stay as they are; flight logs go beside it.  Each step
# prints "step <name> <seconds> s" and its figure; a step that fails stops the script, a flight
# that misses its verdict (the helix within --max-rmse 1 cm, a hover within 5 cm) is reported and
# the script goes on, ending with exit 7.
set -euo pipefail
cd "$(dirname "$0")/.."

CFRL=${CFRL:-.venv/bin/cfrl}
PY=${PY:-.venv/bin/python}
NAME=lab-cf21
HOLDOUT=""
SEED=0
RATES=""
FLIGHTS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --name) NAME=$2; shift 2 ;;
    --holdout) HOLDOUT=$2; shift 2 ;;
    --seed) SEED=$2; shift 2 ;;
    --rates) RATES=yes; shift ;;
    -h|--help) sed -n '2,21p' "$0"; exit 0 ;;
    *) FLIGHTS+=("$1"); shift ;;
  esac
done
if [ ${#FLIGHTS[@]} -eq 0 ]; then
  SHARED=${CFRL_REAL_FLIGHTS:-../shared/data/real_flights}
  FLIGHTS=("$SHARED/nanobench_B2_circle_slow_rep1.csv" "$SHARED/nanobench_B5_helix_slow_rep1.csv"
           "$SHARED/nanobench_B2_circle_fast_rep2.csv" "$SHARED/nanobench_B9_trefoil_fast_rep12.csv")
  [ -n "$HOLDOUT" ] || HOLDOUT="$SHARED/nanobench_B5_helix_fast_rep1.csv"
fi
export CFRL_POLICIES=${CFRL_POLICIES:-$(mktemp -d /tmp/cfrl-lab.XXXXXX)}
export CFRL_SIM_EEPROM=${CFRL_SIM_EEPROM:-$CFRL_POLICIES/eeprom.json}
LOGS=$CFRL_POLICIES/flight_logs
mkdir -p "$LOGS"
URI="sim://?deck=lighthouse&model=$NAME"
echo "lab workflow: model $NAME, policies and logs under $CFRL_POLICIES"
for f in "${FLIGHTS[@]}" ${HOLDOUT:+"$HOLDOUT"}; do
  echo "flight $(basename "$f") sha256 $(sha256sum "$f" | cut -d' ' -f1)"
done

# run STEP-NAME cfrl-args...: time one cfrl command (--json), keep its output under
# $CFRL_POLICIES and print its figure (scripts/lab_figure.py).  A flight whose verdict failed
# (exit 7: it flew and landed, but missed its bar) or a training that did not converge (exit 9:
# its version is written) is reported and the workflow goes on, ending non-zero; any other
# failure stops it.
MISSED=()
run() {
  local name=$1; shift
  local t0 t1 rc=0 out=$CFRL_POLICIES/$name.json
  t0=$(date +%s%N)
  "$CFRL" "$@" --json > "$out" || rc=$?
  t1=$(date +%s%N)
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 7 ] && [ "$rc" -ne 9 ]; then
    echo "step $name failed (exit $rc)" >&2
    exit "$rc"
  fi
  if [ "$rc" -eq 7 ] || [ "$rc" -eq 9 ]; then MISSED+=("$name"); fi
  awk -v n="$name" -v a="$t0" -v b="$t1" 'BEGIN { printf "step %s %.1f s\n", n, (b - a) / 1e9 }'
  "$PY" scripts/lab_figure.py "$name" "$out"
}
last_version() { "$PY" -c 'import json,sys; print(json.load(open(sys.argv[1]))["version"])' "$1"; }

HOLD=()
[ -n "$HOLDOUT" ] && HOLD=(--holdout "$HOLDOUT")
run calibrate \
  sim calibrate "${FLIGHTS[@]}" "${HOLD[@]}" --fit thrust_curve_k,drag_k \
  --effects battery,compensation,thrust_curve --rounds 3 --points 5 --name "$NAME" --force
run trim \
  gains trim --model "$NAME"
run tune \
  tune --sim --model "$NAME" --seed "$SEED"
GAINS=$(last_version "$CFRL_POLICIES/tune.json")
run train_closed_loop \
  train hover --approach closed-loop --config fast --model "$NAME" --randomize --seed "$SEED" --gains "$GAINS"
CLOSED=$(last_version "$CFRL_POLICIES/train_closed_loop.json")
if [ -n "$RATES" ]; then
  run train_rates \
    train hover --approach rates --config fast --model "$NAME" --randomize --seed "$SEED" --gains "$GAINS" \
    --timesteps 4500000 --max-wall-s 1500
  RATES=$(last_version "$CFRL_POLICIES/train_rates.json")
fi
run fly_helix \
  fly helix --deck lighthouse --uri "$URI" --gains "$GAINS" --max-rmse 0.01 --log "$LOGS/helix.mcap" 
run hover_closed_loop \
  hover --policy "$CLOSED" --uri "$URI" --log "$LOGS/hover_closed_loop.mcap"
if [ -n "$RATES" ]; then
  run hover_rates \
    hover --policy "$RATES" --uri "$URI" --log "$LOGS/hover_rates.mcap"
fi
echo "done: gains $GAINS, policies $CLOSED (closed-loop)${RATES:+ and $RATES (rates)} under $CFRL_POLICIES"
if [ ${#MISSED[@]} -gt 0 ]; then
  echo "missed their verdicts: ${MISSED[*]}" >&2
  exit 7
fi
