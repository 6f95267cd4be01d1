#pragma once
// Routing: what a proxy in front of several replicas sees (docs/cluster.md, "Routing").
//
// In: every session-scoped call names its session where a proxy can hash it without parsing
// protobuf: the gRPC metadata `x-sculpt-session: <id>` (the client library sets it on Join,
// Watch, GetSession, Export, DeleteSession), the query parameter of `GET /ws?session=<id>`
// (the page). The routing key is a hint the proxy acts on, so a call whose body names
// another session than its key is refused (INVALID_ARGUMENT naming both): otherwise a
// session could be served by a replica the proxy never sends its other clients to. A call
// without a key is served as before (one replica, no proxy).
//
// Out: every reply carries `x-sculpt-replica: <replica id>`: gRPC initial and trailing
// metadata of every call (a server interceptor), HTTP responses and WebSocket upgrade
// responses as a header (HttpServerOptions::headers). It is how an operator, and the
// tests, see which replica answered.

#include <grpcpp/grpcpp.h>
#include <grpcpp/support/server_interceptor.h>

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>

namespace sculpt::net {

inline constexpr char kSessionMetadata[] = "x-sculpt-session";
inline constexpr char kReplicaMetadata[] = "x-sculpt-replica";
// The query parameter of /ws that carries the routing key.
inline constexpr char kSessionQueryParam[] = "session";
inline constexpr std::size_t kMaxReplicaIdBytes = 64;

// True for a replica id the headers can carry: [A-Za-z0-9_-]{1,64}.
bool is_valid_replica_id(std::string_view id);
// `raw` made valid: every other byte becomes '-', cut to 64 bytes; empty -> "replica".
std::string sanitize_replica_id(std::string_view raw);
// The default id of a replica whose gRPC port is `grpc_port`: "<host name>-<port>",
// sanitized (host names may hold dots, which the id may not).
std::string default_replica_id(std::uint16_t grpc_port);

// The x-sculpt-session metadata of a call; empty when it has none.
std::string routing_key(const grpc::ServerContextBase& context);
// The value of `name` in a URL query ("session=abc&x=1"), percent-decoded ('+' is a space);
// empty when it is absent.
std::string query_param(std::string_view query, std::string_view name);
// OK when `key` is empty (no routing key) or equals `session_id`; else INVALID_ARGUMENT:
// "the session id 'B' differs from the routing key 'A' (<carrier>) ...". `carrier` says
// where the key came from: "metadata x-sculpt-session", "/ws?session=". Ids are quoted
// within the 100 bytes of engine::quote_text.
grpc::Status check_routing_key(std::string_view key, std::string_view session_id,
                               std::string_view carrier);

// The replica id as the gRPC interceptor reads it: set once the server knows it (the
// default needs the gRPC port bound, which may be chosen by the OS), read by every call.
// Thread-safe.
class ReplicaName {
 public:
  void set(std::string id);
  // Empty until set().
  std::string get() const;

 private:
  mutable std::mutex mutex_;
  std::string id_;
};

// A gRPC server interceptor factory (ServerBuilder::experimental().SetInterceptorCreators)
// that adds x-sculpt-replica: name->get() to the initial and the trailing metadata of every
// call, unless the name is still empty.
std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> replica_interceptor(
    std::shared_ptr<const ReplicaName> name);

}  // namespace sculpt::net
