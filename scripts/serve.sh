#!/usr/bin/env bash
# Installs what is missing, builds sculpt-server and the web page, and runs the server in
# the foreground: gRPC on 127.0.0.1:50051, HTTP on 127.0.0.1:8080 (the page at /, /ws,
# /metrics, /healthz), sessions kept in ./sculpt-data. Extra arguments go to `sculpt-server serve` (docs/server.md), e.g.
#   scripts/serve.sh --bind 0.0.0.0 --data-dir /var/lib/sculpt
# Stop it with Ctrl+C (SIGINT) or SIGTERM: it flushes every session and exits 0.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build/release -j"$(nproc)" --target sculpt-server
if [ "${SCULPT_NO_WEB:-0}" != 1 ]; then
  (cd web && npm ci --no-audit --no-fund && npm run build)
fi
exec build/release/server/sculpt-server serve "$@"
