#!/usr/bin/env bash
# The Python package's tests (docs/python.md): creates a venv under target/, installs
# ./ptm-python into it with pip (maturin as the PEP 517 backend, the dev profile: see below),
# builds the `ptm` CLI and the viewer with the `python` feature for `--python-effect`, and runs
# pytest. Exits non-zero when anything fails; prints the time of each step and of the stage.
# With --install-only it makes the venv and installs the Python packages (the network part) and
# stops: scripts/test.sh runs that in the background during its build.
#
# Meant to run after scripts/test.sh's workspace build: the wheel is built with the dev profile
# into the workspace's target (pyproject.toml's release profile is what `pip install
# ./ptm-python` builds for users), so that only pyo3, numpy and ptm-python compile again.
set -euo pipefail
cd "$(dirname "$0")/.."
started=$(date +%s)
step=$started
took() {
    local now
    now=$(date +%s)
    echo "python-test: $1 took $((now - step)) s"
    step=$now
}

python=${PYTHON:-python3}
# A fresh Debian machine: `python3 -m venv` needs python3-venv (ensurepip), and the binaries
# that embed Python link libpython (python3-dev), as scripts/setup.sh installs its packages.
need_apt=()
"$python" -c 'import ensurepip, venv' 2>/dev/null || need_apt+=(python3-venv)
"$python" - <<'EOF' || need_apt+=(python3-dev)
import os, sys, sysconfig
lib = sysconfig.get_config_var("LDLIBRARY") or ""
sys.exit(0 if lib.endswith(".so") and os.path.exists(os.path.join(sysconfig.get_config_var("LIBDIR"), lib)) else 1)
EOF
if [ ${#need_apt[@]} -gt 0 ]; then
    bash scripts/apt-install.sh python-test "${need_apt[@]}"
fi

venv=target/python-venv
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
# maturin in the venv, so that pip builds without an isolated build environment of its own.
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check numpy pytest pillow matplotlib 'maturin>=1.9.4,<2'
took "the venv"
[ "${1:-}" = --install-only ] && exit 0

# The same `pip install ./ptm-python` as the README's, with the dev profile instead of
# pyproject.toml's release one (MATURIN_PEP517_ARGS is passed to maturin's build).
# The venv's maturin is on the PATH for pip's build hook. The crates cargo compiles are listed (the whole log is in target/python-wheel.log).
PATH="$PWD/$venv/bin:$PATH" MATURIN_PEP517_ARGS="--profile dev" "$venv/bin/python" -m pip install --verbose --disable-pip-version-check \
    --no-build-isolation --force-reinstall --no-deps ./ptm-python > target/python-wheel.log 2>&1 ||
    { tail -n 40 target/python-wheel.log; exit 1; }
grep -E '^\s*Compiling ' target/python-wheel.log | sed 's/^ */python-test: wheel: /' || true
took "pip install ./ptm-python (dev profile)"

# The CLI and the viewer with embedded Python (`--python-effect`) are built with the
# workspace's features plus `python`, so that only pyo3, numpy, ptm-python and the two
# programs compile again, and kept under other names; the default binaries are then put back
# in place (cargo keeps both builds).
cargo build --quiet --workspace --bin ptm --bin ptm-viewer --features ptm-cli/python,ptm-viewer/python
cp target/debug/ptm target/debug/ptm-with-python
cp target/debug/ptm-viewer target/debug/ptm-viewer-with-python
cargo build --quiet --workspace --bin ptm --bin ptm-viewer
took "the CLI and the viewer with Python"
export PTM_BINARY="${PTM_TEST_BINARY:-$PWD/target/debug/ptm}"
export PTM_PYTHON_BINARY="$PWD/target/debug/ptm-with-python"
export PTM_PYTHON_VIEWER="$PWD/target/debug/ptm-viewer-with-python"
# The embedded interpreter finds the venv's numpy through VIRTUAL_ENV, as in an activated venv.
export VIRTUAL_ENV="$PWD/$venv"
# The viewer under Xvfb renders with software GL, as in scripts/viewer-smoke.sh.
export WGPU_BACKEND="${WGPU_BACKEND:-gl}"
export LIBGL_ALWAYS_SOFTWARE="${LIBGL_ALWAYS_SOFTWARE:-1}"

status=0
(cd ptm-python && "$VIRTUAL_ENV/bin/python" -m pytest tests -q -p no:cacheprovider) || status=$?
took "pytest"
echo "python-test: the stage took $(($(date +%s) - started)) s"
exit $status
