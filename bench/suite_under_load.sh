#!/usr/bin/env bash
# `make test` on a clean clone of main, three runs in a row, with two busy loops beside it.
#
# The suite must pass on a machine doing other work, not only on an idle one (issue 13). This
# clones the main checkout into a temporary folder (so nothing of a working tree leaks in),
# builds its own fresh .venv once (`make lint`, timed apart), then runs `make test` three times
# while two shell busy loops, at this script's own niceness, each take a core. For each run it
# keeps the wall time, pytest's pass/fail/skip counts and the late and skipped milliseconds of
# every simulated drone the suite powered on (CFRL_SIM_LATENESS_LOG, written by
# cfrl.firmware.board). Figures go to bench/results/suite_under_load.json via
# bench/results_io.py; the full output of each run to bench/results/suite_under_load_runN.log.
#
#   bash bench/suite_under_load.sh [SOURCE_REPO]        # default /work/main, takes ~1 h
#   RUNS=1 NAME=suite_under_load_final bash bench/suite_under_load.sh   # one run, its own result file
set -u
HERE="$(cd "$(dirname "$0")" && pwd)"
SRC="${1:-/work/main}"
RUNS="${RUNS:-3}"
NAME="${NAME:-suite_under_load}"
WORK="$(mktemp -d -t cfrl-suite-XXXXXX)"
PY="${PYTHON:-python3}"
LOAD_BEFORE="$(cut -d' ' -f1-3 /proc/loadavg)"

busy_pids=()
cleanup() {
  for p in "${busy_pids[@]}"; do kill "$p" 2>/dev/null; done
  rm -rf "$WORK"
}
trap cleanup EXIT

git clone -q "$SRC" "$WORK/cfrl" || exit 1
# The shared data (real flights, the reference report) are not in the repository: the suite
# finds them at ../shared beside the checkout, as CI's clean clone of main has them. Give the
# clone the same neighbour: a link to the source checkout's ../shared (or $CFRL_SHARED).
SHARED="${CFRL_SHARED:-$(cd "$SRC/.." && pwd)/shared}"
if [ -d "$SHARED" ]; then
  ln -s "$SHARED" "$WORK/shared"
else
  echo "warning: no shared data at $SHARED: the real-data tests will fail" >&2
fi
COMMIT="$(git -C "$WORK/cfrl" rev-parse --short HEAD)"
cd "$WORK/cfrl" || exit 1

t0=$(date +%s.%N)
make lint > "$WORK/install.log" 2>&1
install_rc=$?
install_s=$("$PY" -c "print($(date +%s.%N) - $t0)")
echo "clone of $SRC at $COMMIT: venv built in ${install_s%.*} s (rc $install_rc)"

for _ in 1 2; do
  bash -c 'while :; do :; done' &
  busy_pids+=("$!")
done

records=()
for run in $(seq 1 "$RUNS"); do
  lat="$WORK/lateness_run$run.jsonl"
  : > "$lat"
  out="$HERE/results/${NAME}_run$run.log"
  mkdir -p "$HERE/results"
  t0=$(date +%s.%N)
  CFRL_SIM_LATENESS_LOG="$lat" make test > "$out" 2>&1
  rc=$?
  wall=$("$PY" -c "print($(date +%s.%N) - $t0)")
  load="$(cut -d' ' -f1-3 /proc/loadavg)"
  echo "run $run: rc $rc in ${wall%.*} s (load $load): $(tail -n 1 "$out")"
  records+=("$run" "$rc" "$wall" "$out" "$lat" "$load")
  # written after every run, so a session that must stop early keeps the runs it has
  "$PY" "$HERE/suite_under_load_write.py" --commit "$COMMIT" --source "$SRC" \
    --install-s "$install_s" --install-rc "$install_rc" --load-before "$LOAD_BEFORE" \
    --busy-loops 2 --planned "$RUNS" --name "$NAME" -- "${records[@]}"
done
