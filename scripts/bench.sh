#!/usr/bin/env bash
# Reproduces BENCHMARKS.md's numbers with one command (issue #8). Run it as root (SCHED_FIFO,
# mlockall) on a machine as quiet as you can get:
#
#   scripts/bench.sh                                # release build, criterion, 5 x 20 s runs, medians
#   RUNS=1 SECONDS=2 scripts/bench.sh               # a quick check of the whole chain
#   TARGET_DIR=/work/target-bench scripts/bench.sh  # reuse a warm target dir
#
# Environment (defaults): TARGET_DIR (target) cargo's target dir; RUNS (5) harness runs;
# SECONDS (20) measuring time of each harness phase (PHASE_SECONDS works too);
# CRITERION_SECONDS (3) measurement time of each criterion bench; RESULTS (benches/results)
# where it writes criterion.txt, run-K.json + run-K.txt for K = 1..RUNS, medians.json and
# medians.md (the medians over the runs, by `teleop-latency --median-of`).

# SECONDS is bash's own clock: take the caller's value only if it came from the environment.
if tr '\0' '\n' </proc/$$/environ 2>/dev/null | grep -q '^SECONDS='; then
    PHASE_SECONDS=${PHASE_SECONDS:-$SECONDS}
fi
set -euo pipefail
cd "$(dirname "$0")/.."
TARGET_DIR=${TARGET_DIR:-target}
# absolute: criterion runs the bench binaries from benches/, and writes its reports under
# $CARGO_TARGET_DIR/criterion relative to there
case $TARGET_DIR in /*) ;; *) TARGET_DIR=$PWD/$TARGET_DIR ;; esac
RUNS=${RUNS:-5}
PHASE_SECONDS=${PHASE_SECONDS:-20}
CRITERION_SECONDS=${CRITERION_SECONDS:-3}
RESULTS=${RESULTS:-benches/results}
export CARGO_TARGET_DIR=$TARGET_DIR
BIN=$TARGET_DIR/release

if [ "$(id -u)" != 0 ]; then
    echo "bench.sh: not root: the real-time phases will run without SCHED_FIFO or fail (see BENCHMARKS.md)" >&2
fi
mkdir -p "$RESULTS"
load() { cut -d' ' -f1-3 /proc/loadavg; }

echo "== release build into $TARGET_DIR"
cargo build --release --workspace

echo "== criterion benches (${CRITERION_SECONDS} s each), load $(load)"
{
    echo "# cargo bench -p teleop-benches --bench tick --bench ipc -- --warm-up-time 1 --measurement-time $CRITERION_SECONDS, $(date -u '+%Y-%m-%d %H:%M UTC'), load $(load)"
    cargo bench -p teleop-benches --bench tick --bench ipc -- --warm-up-time 1 --measurement-time "$CRITERION_SECONDS" 2>&1
} | grep --line-buffered -v '^Benchmarking ' | tee "$RESULTS/criterion.txt"

files=()
for k in $(seq 1 "$RUNS"); do
    echo "== harness run $k of $RUNS (${PHASE_SECONDS} s per phase), load $(load)"
    "$BIN/teleop-latency" --seconds "$PHASE_SECONDS" --json "$RESULTS/run-$k.json" | tee "$RESULTS/run-$k.txt"
    files+=("$RESULTS/run-$k.json")
done

echo "== medians over $RUNS runs"
"$BIN/teleop-latency" --median-of "${files[@]}" --json "$RESULTS/medians.json" --markdown "$RESULTS/medians.md"
echo "bench.sh: wrote $RESULTS/{criterion.txt,run-1..$RUNS.json,medians.json,medians.md}"
