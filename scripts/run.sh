#!/usr/bin/env bash
# Sets up a fresh machine, then opens the viewer (on its built-in sample when no file is given).
# Arguments go to the viewer, e.g. a .ptm file.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo run --release -p ptm-viewer -- "$@"
