#!/usr/bin/env bash
# Installs what is missing, builds sculpt-server and sculpts the standard demo stroke
# offline: the result mesh goes to out/standard.ply and the run's figures to stdout.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build/release -j"$(nproc)" --target sculpt-server
mkdir -p out
build/release/server/sculpt-server replay --base icosphere:3 \
  --strokes tests/data/standard.jsonl --out out/standard.ply --stats
echo "wrote out/standard.ply" >&2
