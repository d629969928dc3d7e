#!/usr/bin/env bash
# Serves the built web viewer (dist/, made by scripts/web-build.sh) on loopback only.
# Usage: bash scripts/web-serve.sh [PORT]   (default 8080), then open http://127.0.0.1:PORT/
# Environment: DIST (the folder to serve).
set -euo pipefail
cd "$(dirname "$0")/.."
dist=${DIST:-dist}
port=${1:-8080}
if [ ! -f "$dist/index.html" ]; then
    echo "web-serve: $dist/index.html is missing; run scripts/web-build.sh first" >&2
    exit 1
fi
echo "web-serve: http://127.0.0.1:$port/"
# Python's server knows the application/wasm type, which streaming compilation needs.
exec python3 -m http.server "$port" --bind 127.0.0.1 --directory "$dist"
