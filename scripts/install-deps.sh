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
node_ok() {
  command -v npm >/dev/null &&
    node -e 'process.exit(Number(process.versions.node.split(".")[0]) >= 18 ? 0 : 1)' 2>/dev/null
}
if [ "${SCULPT_NO_WEB:-0}" != 1 ]; then
  packages+=(chromium)  # the browser test drives Debian's Chromium (tests/e2e)
  # the page (web/) builds with npm on Node.js >= 18: a fresh Debian 12 gets its own (18);
  # a Node.js already on the PATH is kept when it is >= 18. Only the browser tests'
  # playwright-core needs >= 20, and they say so (exit 77) when they cannot run.
  if ! node_ok; then
    if command -v node >/dev/null && ! dpkg-query -W -f='${Status}' nodejs 2>/dev/null | grep -q 'install ok installed'; then
      echo "install-deps: web/ needs Node.js >= 18 with npm; the node on the PATH ($(node --version)) is not from Debian: upgrade it, or set SCULPT_NO_WEB=1" >&2
      exit 1
    fi
    packages+=(nodejs npm)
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
    if [ "${SCULPT_NO_WEB:-0}" != 1 ] && ! node_ok; then
      echo "install-deps: web/ needs Node.js >= 18 with npm, and Debian's is $(node --version 2>/dev/null || echo missing)" >&2
      exit 1
    fi
    exit 0
  fi
  echo "install-deps: apt failed (attempt $attempt), retrying in 15 s" >&2
  sleep 15
done
echo "install-deps: could not install ${missing[*]}" >&2
exit 1
