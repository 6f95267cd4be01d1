#!/usr/bin/env bash
# scripts/cluster.sh [N]: a cluster on this machine (docs/cluster.md). Installs what is
# missing and builds, then starts a PostgreSQL of its own in ./cluster-data (initdb + pg_ctl
# of Debian's `postgresql`; no system service is touched), N replicas of sculpt-server
# (default 3) on loopback ports, and HAProxy in front of them on the usual ports, from
# docker/haproxy.cfg itself: gRPC on 127.0.0.1:50051, HTTP (the page, /ws, /api) on
# 127.0.0.1:8080. Ctrl+C (or SIGTERM) stops them all: the replicas flush their sessions
# and release their leases, then HAProxy and PostgreSQL stop. The sessions stay in
# ./cluster-data for the next run.
#
# Environment: SCULPT_CLUSTER_DIR (./cluster-data), SCULPT_GRPC_PORT (50051),
# SCULPT_HTTP_PORT (8080), SCULPT_PG_PORT (55432); the replicas take the ports from 50061 and
# 8081 up. Extra arguments after N go to every `sculpt-server serve`.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
replicas=${1:-3}
[ $# -gt 0 ] && shift
case "$replicas" in '' | *[!0-9]* | 0) echo "cluster.sh: N must be a positive number" >&2; exit 2 ;; esac
data=${SCULPT_CLUSTER_DIR:-$root/cluster-data}
grpc_port=${SCULPT_GRPC_PORT:-50051}
http_port=${SCULPT_HTTP_PORT:-8080}
pg_port=${SCULPT_PG_PORT:-55432}

scripts/install-deps.sh
cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build/release -j"$(nproc)" --target sculpt-server
if [ "${SCULPT_NO_WEB:-0}" != 1 ] && [ ! -f web/dist/index.html ]; then
  (cd web && npm ci --no-audit --no-fund && npm run build)
fi
server=$root/build/release/server/sculpt-server

# PostgreSQL refuses to run as root: then its programs run as the `postgres` user
pg_bin=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n 1)
as_pg=()
mkdir -p "$data"
if [ "$(id -u)" -eq 0 ]; then
  as_pg=(runuser -u postgres --)
  chown postgres: "$data"
fi
pg_data=$data/postgres
if [ ! -f "$pg_data/PG_VERSION" ]; then
  "${as_pg[@]}" "$pg_bin/initdb" -D "$pg_data" --auth=trust -U sculpt >"$data/initdb.log"
fi

pids=()
stopping=0
stop_all() {
  stopping=1
  # note: a second Ctrl+C (or the TERM a wrapper forwards) must not cut the stop short
  trap '' INT TERM
  trap - EXIT
  echo "cluster.sh: stopping" >&2
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
  "${as_pg[@]}" "$pg_bin/pg_ctl" -D "$pg_data" -m fast -w stop >/dev/null 2>&1 || true
}
trap stop_all INT TERM EXIT

"${as_pg[@]}" "$pg_bin/pg_ctl" -D "$pg_data" -l "$data/postgres.log" -w \
  -o "-c listen_addresses=127.0.0.1 -c port=$pg_port -k $pg_data" start >/dev/null
"${as_pg[@]}" "$pg_bin/createdb" -h 127.0.0.1 -p "$pg_port" -U sculpt sculpt 2>/dev/null || true
store=postgresql://sculpt@127.0.0.1:$pg_port/sculpt

ports=()
for k in $(seq 1 "$replicas"); do
  g=$((50060 + k)) h=$((8080 + k))
  ports+=("$g:$h")
  "$server" serve --store "$store" --replica-id "replica$k" --grpc-port "$g" --http-port "$h" \
    --advertise "127.0.0.1:$g" "$@" 2>"$data/replica$k.log" &
  pids+=($!)
done

# docker/haproxy.cfg with this machine's addresses, by the rule tests/integration/
# haproxy_process.h states: the binds on loopback, each backend's first server line once per
# replica (name, address, id, check port), every other line as it is
awk -v grpc="$grpc_port" -v http="$http_port" -v ports="${ports[*]}" '
  BEGIN { n = split(ports, list, " ") }
  /^(frontend|backend) / { seen = 0 }
  $1 == "bind" && $2 == ":50051" { sub(/:50051/, "127.0.0.1:" grpc) }
  $1 == "bind" && $2 == ":8080" { sub(/:8080/, "127.0.0.1:" http) }
  $1 == "server" {
    if (seen++) next
    for (k = 1; k <= n; k++) {
      split(list[k], p, ":")
      line = $0
      is_grpc = line ~ / proto h2/
      sub(/server [^ ]+ [^ ]+ id [0-9]+/, "server replica" k " 127.0.0.1:" (is_grpc ? p[1] : p[2]) " id " k, line)
      gsub(/ port [0-9]+/, " port " p[2], line)
      print line
    }
    next
  }
  { print }' docker/haproxy.cfg >"$data/haproxy.cfg"
haproxy -q -db -f "$data/haproxy.cfg" 2>"$data/haproxy.log" &
pids+=($!)

echo "cluster.sh: $replicas replicas on $store (logs in $data)" >&2
echo "cluster.sh: gRPC 127.0.0.1:$grpc_port, the page http://127.0.0.1:$http_port/; Ctrl+C stops" >&2
wait -n "${pids[@]}" || true
[ "$stopping" = 1 ] || echo "cluster.sh: a process ended; see the logs in $data" >&2
