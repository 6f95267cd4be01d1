#pragma once
// Access: who may do what with the sessions (docs/server.md, "Access"), decided here and
// nowhere else. A session is shared by capability: its editor key sculpts, undoes and
// deletes it; its viewer key (or the editor key) watches, gets and exports it, and joins it
// read-only. The operator token (--admin-token-file) may do everything to every session,
// and is the only way to list them. With --open every caller may do everything (the
// behaviour before keys, for a trusted network).
//
//   needs          ListSessions  Get/Watch/Export/read-only Join  Join/DeleteSession
//   --open         anyone        anyone                            anyone
//   operator       yes           yes                               yes
//   editor key     no            yes                               yes
//   viewer key     no            yes                               no
//
// A session stored before keys existed has none: only the operator (or --open) opens it.
// Refusals name what is needed: UNAUTHENTICATED when the caller sent no credential at all,
// PERMISSION_DENIED when what it sent is not enough. Keys and tokens never appear in a
// message, a log line or a metric.
//
// Credentials travel as gRPC metadata (`x-sculpt-key: <key>`, `authorization: Bearer
// <token>`), as the HTTP Authorization header, and in Hello.key on the WebSocket.
//
// Thread-safe: immutable after construction.

#include <grpcpp/grpcpp.h>

#include <string>
#include <string_view>

#include "session/keys.h"
#include "session/session.h"

namespace sculpt::net {

inline constexpr char kKeyMetadata[] = "x-sculpt-key";
inline constexpr char kAuthorizationMetadata[] = "authorization";

// What a caller presented; empty fields: not presented.
struct Credentials {
  std::string key;    // a session key
  std::string token;  // the operator token (the Bearer credential)
};

// From a gRPC call's metadata.
Credentials credentials_of(const grpc::ServerContextBase& context);
// The token of an `Authorization: Bearer <token>` value; empty for anything else.
std::string bearer_token(std::string_view authorization);

// What a call needs of a session.
enum class Need {
  kView,  // GetSession, Watch, Export, a read-only Join
  kEdit,  // Join as a sculptor, DeleteSession
};

struct AccessOptions {
  bool open = false;           // --open
  std::string operator_token;  // --admin-token-file's first line; empty: no operator
};

class Access {
 public:
  explicit Access(AccessOptions options);

  bool open() const { return options_.open; }
  // "open" or "keys", for the start-up log line.
  const char* mode() const { return options_.open ? "open" : "keys"; }
  bool has_operator() const { return !options_.operator_token.empty(); }
  // The presented token is the operator's (constant-time comparison).
  bool is_operator(const Credentials& c) const;

  // OK when `c` may do what `need` says to `session`, else the refusal.
  grpc::Status check(const session::Session& session, const Credentials& c, Need need) const;
  // A Join: OK and *read_only (true when `c` only views: a viewer key) or the refusal.
  grpc::Status check_join(const session::Session& session, const Credentials& c,
                          bool* read_only) const;
  // ListSessions: the operator's (or anyone's with --open).
  grpc::Status check_list(const Credentials& c) const;
  // The creation limit (net/creation_limit.h) does not apply to the operator. It does apply
  // with --open: trusting callers with the sessions is not letting them fill the server.
  bool unlimited_creation(const Credentials& c) const { return is_operator(c); }

 private:
  AccessOptions options_;
};

}  // namespace sculpt::net
