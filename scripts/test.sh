#!/usr/bin/env bash
# Sets up a fresh machine, builds everything once (libraries, binaries, plugins, benchmarks,
# examples) and runs every test: the Rust suite, the real viewer under Xvfb, the Python package,
# and the web viewer in headless Chromium. Prints the time of each stage and a summary.
#
# Environment: PTM_TEST_SCALE (default 1) sizes the long randomised loops of the integration
# tests (mutations, truncations); CI runs the default. SKIP_WEB=1 / SKIP_PYTHON=1 skip those stages.
set -euo pipefail
cd "$(dirname "$0")/.."

started_all=$(date +%s)
timings=()
stage() {
    local name=$1
    shift
    local t0
    t0=$(date +%s)
    echo "test: ── $name"
    "$@"
    local took=$(($(date +%s) - t0))
    timings+=("$(printf '%-28s %5d s' "$name" "$took")")
    echo "test: ── $name took $took s"
}

stage "setup" bash scripts/setup.sh

# The downloads of the later stages (Chromium from apt and playwright-core from npm for the
# browser test, the Python packages from PyPI into the venv) wait on the network and the disk,
# not the processors: fetch them while the build below compiles. One after the other, since
# both may call apt.
mkdir -p target
(
    if [ "${SKIP_WEB:-0}" != 1 ]; then bash scripts/web-test.sh --install-only; fi
    if [ "${SKIP_PYTHON:-0}" != 1 ]; then bash scripts/python-test.sh --install-only; fi
) >target/prefetch.log 2>&1 &
prefetch_pid=$!

# Software rendering for GUI tests: the same adapter on every machine, no GPU or display.
export WGPU_BACKEND=gl
export LIBGL_ALWAYS_SOFTWARE=1
export PTM_TEST_SCALE=${PTM_TEST_SCALE:-1}

# One build of the libraries (the plugins' dynamic libraries among them: cargo test alone does
# not build cdylib-only members), the binaries and the examples the GUI stages use; the tests'
# own binaries follow in the next stage. Benchmarks are not built here: CI's clippy checks them.
# --timings: target/cargo-timings/cargo-timing.html shows what each crate cost.
stage "build (libraries, binaries)" cargo build --workspace --lib --bins --examples --timings
target_dir=$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')
export PTM_TEST_BINARY="$target_dir/debug/ptm"

# The web viewer's wasm build shares nothing with the native one (another target, another
# profile), and the stages that follow leave processors idle (tests that run on one thread,
# the real window's waits, pip): it compiles beside them, in a target directory of its own so
# that neither cargo waits for the other's lock. It waits for the prefetch first, which may be
# installing what it needs (the Rust target, wasm-bindgen). The browser test itself runs last,
# alone, since it measures frame times.
web_build_pid=""
if [ "${SKIP_WEB:-0}" != 1 ]; then
    # Its own process group (setsid), so that an early exit below can stop cargo with it.
    PREFETCH_PID=$prefetch_pid setsid bash -c '
        while kill -0 "$PREFETCH_PID" 2>/dev/null; do sleep 2; done
        started=$(date +%s)
        CARGO_TARGET_DIR=target/web-build WEB_PROFILE=web-test bash scripts/web-build.sh
        status=$?
        echo "test: the web viewer build took $(($(date +%s) - started)) s"
        exit $status
    ' >target/web-build.log 2>&1 &
    web_build_pid=$!
    trap 'if [ -n "$web_build_pid" ]; then kill -- -"$web_build_pid" 2>/dev/null || true; fi' EXIT
fi

stage "rust tests" cargo test --workspace --no-fail-fast

# Before anything else can call apt (the Python stage may): the background downloads are done.
if ! wait "$prefetch_pid"; then
    cat target/prefetch.log >&2
    echo "test: installing the later stages' tools (Chromium, playwright-core, the Python packages) failed" >&2
    exit 1
fi

# The real viewer in a real window under Xvfb.
stage "viewer under Xvfb" bash scripts/viewer-smoke.sh

if [ "${SKIP_PYTHON:-0}" != 1 ] && [ -f scripts/python-test.sh ]; then
    stage "python package" bash scripts/python-test.sh
fi

# The web viewer (docs/web.md): the wasm build, served on loopback and driven in headless
# Chromium; screenshots go to target/web-screenshots/.
if [ "${SKIP_WEB:-0}" != 1 ]; then
    web_build_done() {
        local status=0
        wait "$web_build_pid" || status=$?
        web_build_pid=""
        cat target/web-build.log
        return $status
    }
    stage "web viewer build (the rest)" web_build_done
    stage "web viewer" env SKIP_WEB_BUILD=1 bash scripts/web-test.sh
fi

echo "test: stages"
for t in "${timings[@]}"; do echo "test:   $t"; done
echo "test: all stages took $(($(date +%s) - started_all)) s"
