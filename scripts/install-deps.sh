#!/usr/bin/env bash
# Installs the Debian packages the project builds with. Idempotent: it installs only what
# is missing, so a second run costs a dpkg query and nothing else.
set -euo pipefail

packages=(
  cmake g++ make pkg-config
  libopenmesh-dev libeigen3-dev
  libdraco-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libgtest-dev libgmock-dev libbenchmark-dev
  libboost-dev libsqlite3-dev
)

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
