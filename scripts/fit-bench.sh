#!/usr/bin/env bash
# Times `ptm fit` end to end as a user runs it (decode + fit + write, with and without the
# quality report), on a generated capture of JPEG photographs, and prints the command's own
# stage figures, the wall time, the CPU time and the peak resident memory (/usr/bin/time -v) of
# every run.
#
#   scripts/fit-bench.sh                 # 50 photographs of 1024², 2 threads, 3 runs of each
#   N=60 W=4000 H=3000 RUNS=1 MODES="--memory=600M ''" FORMATS=LRGB REPORTS=on scripts/fit-bench.sh
#
# Environment: N, W, H (the capture), THREADS (default 2), RUNS (default 3, alternating the
# variants), FORMATS (default "LRGB RGB"), REPORTS (default "on off"), MODES (extra arguments
# per variant, space-separated, '' for none; default ''), PTMS (the `ptm` binaries to alternate,
# e.g. a build of the commit before a change and this one; default: this tree's release build),
# DIR (default /tmp/ptm-fit-bench: the capture is made once per size and reused; it is never
# written into the repository), CFITTER (the C fitter to time beside ours, alternating with our
# runs: rti-builder's `ptm-encoder`, built from its own sources outside this repository, see
# docs/capture.md "End to end"; its OpenMP threads are THREADS).
set -euo pipefail
cd "$(dirname "$0")/.."

N=${N:-50}
W=${W:-1024}
H=${H:-$W}
THREADS=${THREADS:-2}
RUNS=${RUNS:-3}
FORMATS=${FORMATS:-LRGB RGB}
REPORTS=${REPORTS:-on off}
MODES=${MODES:-"''"}
DIR=${DIR:-/tmp/ptm-fit-bench}
capture="$DIR/${N}x${W}x${H}"

target=$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')
# Builds only what is missing: given binaries are timed as they are.
if [ -z "${PTMS:-}" ]; then
    nice -n 10 cargo build --release -q -p ptm-cli
fi
PTMS=${PTMS:-$target/release/ptm}
if [ ! -f "$capture/lights.lp" ]; then
    nice -n 10 cargo build --release -q -p ptm-fit --example make_capture
    "$target/release/examples/make_capture" "$capture" "$N" "$W" "$H"
fi

echo "fit-bench: $N photographs of $W × $H in $capture, $THREADS threads, $RUNS runs; $(uptime)"
eval "modes=($MODES)"
for run in $(seq 1 "$RUNS"); do
    for format in $FORMATS; do
        for report in $REPORTS; do
            for mode in "${modes[@]}"; do
              if [ -n "${CFITTER:-}" ] && [ "$report" = "${REPORTS%% *}" ] && [ "$mode" = "${modes[0]}" ]; then
                log=$(mktemp)
                OMP_NUM_THREADS=$THREADS /usr/bin/time -v "$CFITTER" -f "PTM_FORMAT_$format" -o "$capture/c-$format.ptm" \
                    "$capture/lights.lp" >/dev/null 2>"$log" || { cat "$log"; exit 1; }
                wall=$(sed -n 's/.*Elapsed (wall clock) time (h:mm:ss or m:ss): //p' "$log")
                rss=$(sed -n 's/.*Maximum resident set size (kbytes): //p' "$log")
                cpu=$(awk -F': ' '/User time|System time/ { t += $2 } END { printf "%.2f", t }' "$log")
                printf 'run %d %-4s C fitter %s: wall %s, CPU %s s, peak RSS %d MB\n' \
                    "$run" "$format" "$CFITTER" "$wall" "$cpu" $((rss / 1024))
                rm -f "$log"
              fi
              for ptm in $PTMS; do
                args=(fit "$capture/lights.lp" -o "$capture/out-$format.ptm" --format "$format" --threads "$THREADS")
                [ "$report" = off ] && args+=(--no-report)
                [ -n "$mode" ] && args+=("$mode")
                log=$(mktemp)
                /usr/bin/time -v "$ptm" "${args[@]}" >/dev/null 2>"$log" || { cat "$log"; exit 1; }
                wall=$(sed -n 's/.*Elapsed (wall clock) time (h:mm:ss or m:ss): //p' "$log")
                rss=$(sed -n 's/.*Maximum resident set size (kbytes): //p' "$log")
                # CPU seconds (user + system): steadier than the wall clock on a shared machine.
                cpu=$(awk -F': ' '/User time|System time/ { t += $2 } END { printf "%.2f", t }' "$log")
                stages=$(grep '^stages:' "$log" || true)
                where=$(grep -o 'fitting in memory[^:]*\|fitting band by band[^:]*' "$log" | head -1 || true)
                printf 'run %d %-4s report %-3s %-14s %s: wall %s, CPU %s s, peak RSS %d MB; %s; %s\n' \
                    "$run" "$format" "$report" "${mode:-default}" "$ptm" "$wall" "$cpu" $((rss / 1024)) "$where" "$stages"
                rm -f "$log"
              done
            done
        done
    done
done
echo "fit-bench: done; $(uptime)"
