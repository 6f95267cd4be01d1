#pragma once
// SculptServer: the whole service of `sculpt-server serve` in one object: the session
// registry (restored from the data dir), the gRPC service on one port and the HTTP endpoint
// on another: /metrics (Prometheus text format), /healthz, the browser client's JSON API
// (GET and POST /api/sessions), its WebSocket (GET /ws, net/websocket_join.h) and its
// static files (docs/web.md). Both ports authorize by net/access.h and count creations by
// one net/creation_limit.h. Every reply of either port carries x-sculpt-replica (the replica
// id), and session-scoped calls are checked against their routing key (net/routing.h).

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "net/access.h"
#include "session/registry.h"

namespace sculpt::net {

struct ServeOptions {
  std::string bind_address = "127.0.0.1";
  std::uint16_t grpc_port = 50051;  // 0: any free port
  std::uint16_t http_port = 8080;   // 0: any free port
  // The built web page (web/dist). Empty: "web/dist" under the current directory if it
  // exists, else the page's paths answer 404 saying how to build it. A given directory
  // that does not exist fails start().
  std::string web_dir;
  // Who may do what (net/access.h): --open, --admin-token-file.
  AccessOptions access;
  // Sessions one caller address may create per hour (net/creation_limit.h); 0: no limit.
  std::size_t max_creates_per_hour = 8;
  // Both set: TLS on both ports (gRPC, HTTPS/WSS) with this PEM certificate chain and key
  // (net/tls.h); a file that cannot be read or does not fit fails start(). Empty: plaintext.
  std::string tls_cert_file;
  std::string tls_key_file;
  // Origins besides the server's own whose pages may open /ws (WebSocketOptions).
  std::vector<std::string> allowed_origins;
  // The name of this replica in every reply's x-sculpt-replica: [A-Za-z0-9_-]{1,64}
  // (anything else fails start()). Empty: "<host name>-<gRPC port>" (net/routing.h).
  std::string replica_id;
  // Liveness through proxies (docs/cluster.md, "Routing"): gRPC keepalive PINGs after this
  // long without activity on a connection (unanswered for 10 s: the connection is dropped),
  // and clients' PINGs accepted as often as every second; a gRPC stream that wrote nothing
  // for this long writes a KeepAlive message; a WebSocket silent for this long is pinged
  // (and dropped after twice this long without an answer). Zero: none of these.
  std::chrono::seconds keepalive{20};
  session::RegistryOptions registry;
};

class SculptServer {
 public:
  // Restores the sessions, then listens. Null with *error set on failure (store, ports).
  static std::unique_ptr<SculptServer> start(const ServeOptions& options, std::string* error);
  ~SculptServer();

  std::uint16_t grpc_port() const;
  std::uint16_t http_port() const;
  // ServeOptions::replica_id, or its default.
  const std::string& replica_id() const;

  // SIGTERM: refuse new work, flush every session (no checkpoint: a restart replays the log
  // since the last one), end every stream with UNAVAILABLE, then stop both listeners.
  // Idempotent.
  void shutdown();
  // Session creations still building (after shutdown() their callers have had UNAVAILABLE
  // and they store nothing): destroying the server waits for them, for seconds on a big
  // base; a stop bounded in time exits the process instead.
  std::size_t creations_in_flight() const;

  struct Impl;

 private:
  explicit SculptServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace sculpt::net
