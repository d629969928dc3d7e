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
cargo test --workspace --no-fail-fast

# The web viewer (docs/web.md): the wasm build, served on loopback and driven in headless
# Chromium; screenshots go to target/web-screenshots/. It needs ptm-viewer in the workspace.
packages=$(cargo metadata --no-deps --format-version 1)
if grep -q '"name":"ptm-viewer"' <<<"$packages"; then
    bash scripts/web-test.sh
else
    echo "test: web viewer test skipped: ptm-viewer is not a workspace member yet"
fi
