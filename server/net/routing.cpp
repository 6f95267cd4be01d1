#include "net/routing.h"

#include <unistd.h>

#include <array>
#include <cctype>
#include <utility>

#include "engine/errors.h"

namespace sculpt::net {

namespace {

bool is_id_byte(char c) {
  const auto u = static_cast<unsigned char>(c);
  return std::isalnum(u) || c == '-' || c == '_';
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

std::string percent_decode(std::string_view in) {
  std::string out;
  out.reserve(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (in[i] == '+') {
      out += ' ';
    } else if (in[i] == '%' && i + 2 < in.size() && hex_value(in[i + 1]) >= 0 &&
               hex_value(in[i + 2]) >= 0) {
      out += static_cast<char>(hex_value(in[i + 1]) * 16 + hex_value(in[i + 2]));
      i += 2;
    } else {
      out += in[i];
    }
  }
  return out;
}

class ReplicaInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit ReplicaInterceptor(std::string id) : id_(std::move(id)) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    using grpc::experimental::InterceptionHookPoints;
    if (!id_.empty()) {
      if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_INITIAL_METADATA))
        methods->GetSendInitialMetadata()->emplace(kReplicaMetadata, id_);
      if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_STATUS))
        methods->GetSendTrailingMetadata()->emplace(kReplicaMetadata, id_);
    }
    methods->Proceed();
  }

 private:
  const std::string id_;
};

class ReplicaInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit ReplicaInterceptorFactory(std::shared_ptr<const ReplicaName> name)
      : name_(std::move(name)) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo*) override {
    return new ReplicaInterceptor(name_->get());
  }

 private:
  const std::shared_ptr<const ReplicaName> name_;
};

}  // namespace

bool is_valid_replica_id(std::string_view id) {
  if (id.empty() || id.size() > kMaxReplicaIdBytes) return false;
  for (const char c : id)
    if (!is_id_byte(c)) return false;
  return true;
}

std::string sanitize_replica_id(std::string_view raw) {
  std::string out(raw.substr(0, kMaxReplicaIdBytes));
  for (char& c : out)
    if (!is_id_byte(c)) c = '-';
  return out.empty() ? std::string("replica") : out;
}

std::string default_replica_id(std::uint16_t grpc_port) {
  std::array<char, 256> host{};
  if (gethostname(host.data(), host.size() - 1) != 0) host[0] = '\0';
  std::string suffix = std::to_string(grpc_port);
  suffix.insert(suffix.begin(), '-');  // note: "-" + ... trips g++ 12's -Wrestrict (PR 105329)
  // note: the port is what tells replicas on one host apart: keep it whole
  std::string name = sanitize_replica_id(host.data());
  if (name.size() + suffix.size() > kMaxReplicaIdBytes)
    name.resize(kMaxReplicaIdBytes - suffix.size());
  return name + suffix;
}

std::string routing_key(const grpc::ServerContextBase& context) {
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find(kSessionMetadata);
  if (it == metadata.end()) return {};
  return std::string(it->second.data(), it->second.size());
}

std::string query_param(std::string_view query, std::string_view name) {
  while (!query.empty()) {
    const std::size_t amp = query.find('&');
    const std::string_view pair = query.substr(0, amp);
    const std::size_t eq = pair.find('=');
    if (percent_decode(pair.substr(0, eq)) == name)
      return eq == std::string_view::npos ? std::string() : percent_decode(pair.substr(eq + 1));
    if (amp == std::string_view::npos) break;
    query.remove_prefix(amp + 1);
  }
  return {};
}

grpc::Status check_routing_key(std::string_view key, std::string_view session_id,
                               std::string_view carrier) {
  if (key.empty() || key == session_id) return grpc::Status::OK;
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                      "the session id " + engine::quote_text(session_id) +
                          " differs from the routing key " + engine::quote_text(key) + " (" +
                          std::string(carrier) +
                          "): a proxy routes this call by the key, so both must name the same "
                          "session");
}

void ReplicaName::set(std::string id) {
  std::lock_guard lock(mutex_);
  id_ = std::move(id);
}

std::string ReplicaName::get() const {
  std::lock_guard lock(mutex_);
  return id_;
}

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> replica_interceptor(
    std::shared_ptr<const ReplicaName> name) {
  return std::make_unique<ReplicaInterceptorFactory>(std::move(name));
}

}  // namespace sculpt::net
