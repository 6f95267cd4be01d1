#!/usr/bin/env bash
# Installs what is missing, builds everything and runs every test: once in Release, once
# under AddressSanitizer + UndefinedBehaviorSanitizer. CI runs exactly this (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/check-format.sh  # formatting first: it takes a second, a build takes minutes
# the browser client: npm packages from the lockfile, then the page (web/dist)
(cd web && npm ci --no-audit --no-fund && npm run build)
# note: in CI the browser test must run, never skip; its runner (playwright-core) needs
# Node.js >= 20, so on Debian 12's Node 18 it is skipped, saying why
if node -e 'process.exit(Number(process.versions.node.split(".")[0]) >= 20 ? 0 : 1)'; then
  export SCULPT_E2E_REQUIRED=1
fi
jobs=$(nproc)

cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release -DSCULPT_WERROR=ON
cmake --build build/release -j"$jobs"
ctest --test-dir build/release --output-on-failure -j"$jobs"

if [ "${SCULPT_SKIP_SANITIZERS:-0}" != 1 ]; then
  cmake -S . -B build/asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSCULPT_SANITIZE=ON \
        -DSCULPT_BUILD_BENCH=OFF -DSCULPT_WERROR=ON
  cmake --build build/asan -j"$jobs"
  # note: the randomized stroke tests run fewer dabs under the sanitizers (10x slower);
  # tests/lsan.supp names the third-party leaks LeakSanitizer is told to ignore
  export LSAN_OPTIONS="suppressions=$PWD/tests/lsan.supp"
  SCULPT_RANDOM_DABS=250 ctest --test-dir build/asan --output-on-failure -j"$jobs"
fi
