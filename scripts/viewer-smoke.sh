#!/usr/bin/env bash
# The real viewer in a real window under Xvfb: it opens a fixture, renders a few frames, saves a
# screenshot of its window and exits on its own; the PNG must show a picture, not a blank.
set -euo pipefail
cd "$(dirname "$0")/.."
export WGPU_BACKEND=${WGPU_BACKEND:-gl}
export LIBGL_ALWAYS_SOFTWARE=1
mkdir -p target/viewer
timeout 300 xvfb-run -a -s "-screen 0 1280x800x24" \
    cargo run -q -p ptm-viewer -- tests/fixtures/ptmfitter-8x5/reference_8x5.ptm --screenshot target/viewer/screenshot.png
cargo run -q -p ptm-viewer --example png_stats -- target/viewer/screenshot.png --min-colours 64
