#!/usr/bin/env bash
# Installs the Debian packages the project builds with. Idempotent: it installs only what
# is missing, so a second run costs a dpkg query and nothing else.
# SCULPT_NO_WEB=1 leaves out the browser client's needs (Chromium for its test, Node.js for
# its build): the Docker image builds the server only.
set -euo pipefail

packages=(
  cmake g++ make pkg-config
  libopenmesh-dev libeigen3-dev
  libdraco-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libgtest-dev libgmock-dev libbenchmark-dev
  libboost-dev libsqlite3-dev
  libpq-dev postgresql     # the PostgreSQL store (libpq); its tests run initdb + pg_ctl of their own
  haproxy                  # routing to replicas (docker/haproxy.cfg); the routing tests start their own
  libssl-dev openssl       # HTTPS/WSS, session keys (random bytes, SHA-256); tests make certificates
  libgoogle-perftools-dev  # tcmalloc for sculpt-server
  clang-format             # scripts/check-format.sh: CI fails on a difference from .clang-format
)
if [ "${SCULPT_NO_WEB:-0}" != 1 ]; then
  packages+=(chromium)  # the browser test drives Debian's Chromium (tests/e2e)
  # the page (web/) builds with npm on Node.js >= 18 (Debian 12's); only the browser test's
  # playwright-core needs >= 20, and the test says so when it cannot run
  if ! command -v npm >/dev/null ||
     ! node -e 'process.exit(Number(process.versions.node.split(".")[0]) >= 18 ? 0 : 1)' 2>/dev/null; then
    echo "install-deps: web/ needs Node.js >= 18 with npm (Debian 12: apt-get install nodejs npm; or set SCULPT_NO_WEB=1)" >&2
    exit 1
  fi
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
sudo_cmd=()
[ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
# note: another apt may hold the lock for a while on a fresh machine; wait for it, never kill it
for attempt in 1 2 3 4 5 6 7 8 9 10; do
  if "${sudo_cmd[@]}" apt-get update -qq && \
     DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"; then
    exit 0
  fi
  echo "install-deps: apt failed (attempt $attempt), retrying in 15 s" >&2
  sleep 15
done
echo "install-deps: could not install ${missing[*]}" >&2
exit 1
