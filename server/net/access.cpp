#include "net/access.h"

#include <utility>

namespace sculpt::net {
namespace {

using session::KeyRole;

grpc::Status unauthenticated(std::string m) {
  return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, std::move(m));
}
grpc::Status denied(std::string m) {
  return grpc::Status(grpc::StatusCode::PERMISSION_DENIED, std::move(m));
}

std::string session_name(const session::Session& s) { return "session '" + s.id() + "'"; }

}  // namespace

Credentials credentials_of(const grpc::ServerContextBase& context) {
  Credentials c;
  const auto& metadata = context.client_metadata();
  if (const auto it = metadata.find(kKeyMetadata); it != metadata.end())
    c.key.assign(it->second.data(), it->second.size());
  if (const auto it = metadata.find(kAuthorizationMetadata); it != metadata.end())
    c.token = bearer_token(std::string_view(it->second.data(), it->second.size()));
  return c;
}

std::string bearer_token(std::string_view authorization) {
  constexpr std::string_view kScheme = "Bearer ";
  if (!authorization.starts_with(kScheme)) return {};
  return std::string(authorization.substr(kScheme.size()));
}

Access::Access(AccessOptions options) : options_(std::move(options)) {}

bool Access::is_operator(const Credentials& c) const {
  return has_operator() && !c.token.empty() &&
         session::constant_time_equal(c.token, options_.operator_token);
}

grpc::Status Access::check(const session::Session& session, const Credentials& c, Need need) const {
  if (options_.open || is_operator(c)) return grpc::Status::OK;
  const char* needed = need == Need::kEdit ? "its editor key" : "its editor or viewer key";
  if (!session.has_keys()) {
    const std::string m = session_name(session) +
                          " was stored before sessions had keys: only the operator token "
                          "opens it (authorization: Bearer <token>)";
    return c.key.empty() && c.token.empty() ? unauthenticated(m) : denied(m);
  }
  if (c.key.empty()) {
    std::string m = session_name(session) + " needs " + needed + " (" + kKeyMetadata +
                    ", or Hello.key on the WebSocket)";
    return c.token.empty() ? unauthenticated(std::move(m)) : denied(std::move(m));
  }
  const KeyRole role = session.key_role(c.key);
  if (role == KeyRole::kEditor || (role == KeyRole::kViewer && need == Need::kView))
    return grpc::Status::OK;
  if (role == KeyRole::kViewer)
    return denied("the viewer key of " + session_name(session) +
                  " only watches: sculpting, undo and deleting need its editor key");
  return denied("the key does not open " + session_name(session) + ": it needs " + needed);
}

grpc::Status Access::check_join(const session::Session& session, const Credentials& c,
                                bool* read_only) const {
  *read_only = false;
  if (check(session, c, Need::kEdit).ok()) return grpc::Status::OK;
  grpc::Status viewing = check(session, c, Need::kView);
  if (viewing.ok()) *read_only = true;
  return viewing;
}

grpc::Status Access::check_list(const Credentials& c) const {
  if (options_.open || is_operator(c)) return grpc::Status::OK;
  const std::string m = has_operator()
                            ? "listing sessions needs the operator token (authorization: Bearer "
                              "<token>; sculpt-server --admin-token-file)"
                            : "listing sessions needs the operator token, and this server has "
                              "no operator (start it with --admin-token-file FILE, or --open)";
  return c.token.empty() ? unauthenticated(m) : denied(m);
}

}  // namespace sculpt::net
