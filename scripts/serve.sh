#!/usr/bin/env bash
# Installs what is missing, builds sculpt-server and runs it in the foreground:
# gRPC on 127.0.0.1:50051, HTTP (/metrics, /healthz) on 127.0.0.1:8080, sessions kept in
# ./sculpt-data. Extra arguments go to `sculpt-server serve` (docs/server.md), e.g.
#   scripts/serve.sh --bind 0.0.0.0 --data-dir /var/lib/sculpt
# Stop it with Ctrl+C (SIGINT) or SIGTERM: it flushes every session and exits 0.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build/release -j"$(nproc)" --target sculpt-server
exec build/release/server/sculpt-server serve "$@"
