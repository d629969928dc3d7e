#!/usr/bin/env bash
# The Python package's tests (docs/python.md): creates a venv under target/, installs
# ./ptm-python into it with pip (maturin builds the release wheel), builds the `ptm` CLI the
# tests compare against (and one with the `python` feature for `--python-effect`), and runs
# pytest. Exits non-zero when anything fails; pytest's summary line is the last it prints.
set -euo pipefail
cd "$(dirname "$0")/.."

python=${PYTHON:-python3}
venv=target/python-venv
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check numpy pytest pillow matplotlib

started=$(date +%s)
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps ./ptm-python
echo "python-test: pip install ./ptm-python took $(( $(date +%s) - started )) s"

# The CLI the renders are compared with: scripts/test.sh's build (PTM_TEST_BINARY) if given. The
# CLI with embedded Python (`--python-effect`) is built with the workspace's features plus
# `python`, so that only pyo3, ptm-python and ptm-cli compile again, and kept under another
# name; the default binary is then put back in place (cargo keeps both builds).
cargo build --quiet --workspace --bin ptm --features ptm-cli/python
cp target/debug/ptm target/debug/ptm-with-python
cargo build --quiet --workspace --bin ptm
export PTM_BINARY="${PTM_TEST_BINARY:-$PWD/target/debug/ptm}"
export PTM_PYTHON_BINARY="$PWD/target/debug/ptm-with-python"
# The embedded interpreter finds the venv's numpy through VIRTUAL_ENV, as in an activated venv.
export VIRTUAL_ENV="$PWD/$venv"

cd ptm-python
"$VIRTUAL_ENV/bin/python" -m pytest tests -q -p no:cacheprovider
