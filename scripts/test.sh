#!/usr/bin/env bash
# Sets up a fresh machine, builds everything once (libraries, binaries, plugins, benchmarks,
# examples) and runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

# Software rendering for GUI tests: the same adapter on every machine, no GPU or display.
export WGPU_BACKEND=gl
export LIBGL_ALWAYS_SOFTWARE=1

# One build of every target, so that the plugin dynamic libraries exist before the tests load
# them (cargo test alone does not build cdylib-only members).
cargo build --workspace --all-targets
export PTM_TEST_BINARY="$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')/debug/ptm"
cargo test --workspace --no-fail-fast

# The real viewer in a real window under Xvfb: it opens a fixture, renders a few frames, saves a
# screenshot of its window and exits on its own; the PNG must show a picture, not a blank.
mkdir -p target/viewer
timeout 300 xvfb-run -a -s "-screen 0 1280x800x24" \
    cargo run -q -p ptm-viewer -- tests/fixtures/ptmfitter-8x5/reference_8x5.ptm --screenshot target/viewer/screenshot.png
cargo run -q -p ptm-viewer --example png_stats -- target/viewer/screenshot.png --min-colours 64

# The web viewer (docs/web.md): the wasm build, served on loopback and driven in headless
# Chromium; screenshots go to target/web-screenshots/. It needs ptm-viewer in the workspace.
packages=$(cargo metadata --no-deps --format-version 1)
if grep -q '"name":"ptm-viewer"' <<<"$packages"; then
    bash scripts/web-test.sh
else
    echo "test: web viewer test skipped: ptm-viewer is not a workspace member yet"
fi
