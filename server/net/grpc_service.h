#pragma once
// The gRPC service `sculpt.v1.Sculpt` over the session registry (proto/sculpt/v1/sculpt.proto).
//
// Callback API: no thread per stream. A Join or Watch stream's reactor is the transport of
// a ParticipantDriver (net/participant_driver.h: the Hello, one write at a time from the
// participant's coalescing Outbox, the end). Every request is validated here, in the
// driver or in the session; errors are statuses with a message (net/status.h:
// INVALID_ARGUMENT, NOT_FOUND, RESOURCE_EXHAUSTED, FAILED_PRECONDITION, UNAVAILABLE).
// Every call is authorized by net/access.h from its metadata (UNAUTHENTICATED,
// PERMISSION_DENIED); CreateSession counts against the caller's CreationLimit. A
// session-scoped call whose x-sculpt-session metadata names another session than its
// request is refused (INVALID_ARGUMENT, net/routing.h). A stream that wrote nothing for the
// keepalive period writes a KeepAlive message (net/stream_keepalive.h).

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <memory>

#include "net/access.h"
#include "net/creation_limit.h"
#include "net/participant_driver.h"
#include "net/stream_keepalive.h"
#include "sculpt/v1/sculpt.grpc.pb.h"
#include "session/registry.h"
#include "telemetry/metrics.h"

namespace sculpt::net {

class SculptService final : public v1::Sculpt::CallbackService {
 public:
  // Every argument outlives the service; `metrics` may be null; `keepalive` zero: streams
  // write no KeepAlive messages.
  SculptService(session::SessionRegistry& registry, const Access& access,
                CreationLimit& creation_limit, telemetry::Registry* metrics,
                std::chrono::milliseconds keepalive);

  grpc::ServerUnaryReactor* CreateSession(grpc::CallbackServerContext* context,
                                          const v1::CreateSessionRequest* request,
                                          v1::SessionInfo* response) override;
  grpc::ServerUnaryReactor* ListSessions(grpc::CallbackServerContext* context,
                                         const v1::ListSessionsRequest* request,
                                         v1::ListSessionsResponse* response) override;
  grpc::ServerUnaryReactor* GetSession(grpc::CallbackServerContext* context,
                                       const v1::GetSessionRequest* request,
                                       v1::SessionInfo* response) override;
  grpc::ServerUnaryReactor* Export(grpc::CallbackServerContext* context,
                                   const v1::ExportRequest* request,
                                   v1::ExportResponse* response) override;
  grpc::ServerUnaryReactor* DeleteSession(grpc::CallbackServerContext* context,
                                          const v1::DeleteSessionRequest* request,
                                          v1::DeleteSessionResponse* response) override;
  grpc::ServerBidiReactor<v1::ClientMessage, v1::ServerMessage>* Join(
      grpc::CallbackServerContext* context) override;
  grpc::ServerWriteReactor<v1::ServerMessage>* Watch(grpc::CallbackServerContext* context,
                                                     const v1::WatchRequest* request) override;

  // Join and Watch streams not yet done (a reactor's OnDone not yet run).
  int open_streams() const { return open_streams_->load(); }

 private:
  session::SessionRegistry& registry_;
  const Access& access_;
  CreationLimit& creation_limit_;
  std::shared_ptr<StreamMetrics> metrics_;  // null without a telemetry registry
  std::shared_ptr<std::atomic<int>> open_streams_ = std::make_shared<std::atomic<int>>(0);
  StreamKeepAlive keepalive_;
};

}  // namespace sculpt::net
