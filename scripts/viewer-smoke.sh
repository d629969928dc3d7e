#!/usr/bin/env bash
# The real viewer in a real window under Xvfb (docs/viewer.md, "Tests"): each run opens files,
# renders, saves a screenshot of its window and exits on its own; every PNG must show the map
# (not a blank window, not the empty image area). Runs:
#   1. a good fixture;
#   2. a bad file, then the good one: the good one is shown;
#   3. the good one, then a bad file: the good one stays on screen (with the error).
set -euo pipefail
cd "$(dirname "$0")/.."
export WGPU_BACKEND="${WGPU_BACKEND:-gl}"
export LIBGL_ALWAYS_SOFTWARE="${LIBGL_ALWAYS_SOFTWARE:-1}"
out=target/viewer
mkdir -p "$out"
good=tests/fixtures/ptmfitter-8x5/reference_8x5.ptm
bad="$out/not-a-map.txt"
printf 'these are notes, not a reflectance map\n' > "$bad"
# The workspace build (scripts/test.sh) made both; building one package alone would resolve other
# features and compile the dependencies again.
cargo build -q --workspace --bins --examples
bin=target/debug/ptm-viewer
stats=target/debug/examples/png_stats
run() {
    local name=$1
    shift
    timeout 300 xvfb-run -a -s "-screen 0 1280x800x24" "$bin" "$@" --no-restore --screenshot "$out/$name.png"
    "$stats" "$out/$name.png" --min-colours 64 --centre-not-background
}
run screenshot "$good"
run bad-then-good "$bad" "$good"
run good-then-bad "$good" "$bad"
echo "viewer-smoke: ok (screenshots in $out/)"
