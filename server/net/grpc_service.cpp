#include "net/grpc_service.h"

#include <grpcpp/alarm.h>

#include <chrono>
#include <mutex>
#include <string>
#include <utility>

#include "net/participant_driver.h"
#include "net/routing.h"
#include "net/status.h"
#include "net/stream_keepalive.h"
#include "telemetry/log.h"

namespace sculpt::net {

using session::Session;
using telemetry::Level;
using telemetry::log;

namespace {

// A Join or Watch stream: a ServerBidiReactor or ServerWriteReactor (`Reactor`) as the
// transport of a ParticipantDriver, which does the rest; the stream's routing key is the
// call's x-sculpt-session metadata, and it writes KeepAlive messages when idle. Deletes
// itself when done.
template <class Reactor>
class DrivenReactor : public Reactor, private ParticipantDriver::Transport {
 public:
  DrivenReactor(session::SessionRegistry& registry, const Access& access,
                grpc::CallbackServerContext& context, std::shared_ptr<StreamMetrics> metrics,
                std::shared_ptr<std::atomic<int>> open_streams, StreamKeepAlive& keepalive)
      : context_(&context),
        driver_(registry, access, credentials_of(context), *this, std::move(metrics)),
        open_streams_(std::move(open_streams)),
        peer_(context.peer()),
        keepalive_(keepalive) {
    ++*open_streams_;
    driver_.expect_session(routing_key(context), std::string("metadata ") + kSessionMetadata);
    keepalive_entry_ =
        keepalive_.add([this, idle = keepalive_.idle()] { driver_.keep_alive(idle); });
  }

  void OnWriteDone(bool ok) override { driver_.on_write_done(ok); }
  void OnCancel() override { driver_.on_cancel(); }
  void OnDone() override {
    keepalive_.remove(keepalive_entry_);  // no tick reaches the driver after this
    driver_.on_done();
    --*open_streams_;
    delete this;
  }

 protected:
  grpc::CallbackServerContext* const context_;  // outlives the reactor
  ParticipantDriver driver_;

 private:
  void start_write(const v1::ServerMessage& message) override { this->StartWrite(&message); }
  void finish(const grpc::Status& status) override {
    this->Finish(status.ok() ? grpc::Status::OK : status);
  }
  std::string peer() const override { return peer_; }
  void set_owner_hint(const std::string& address) override {
    context_->AddTrailingMetadata(kOwnerMetadata, address);
  }

  const std::shared_ptr<std::atomic<int>> open_streams_;
  const std::string peer_;
  StreamKeepAlive& keepalive_;
  std::shared_ptr<StreamKeepAlive::Entry> keepalive_entry_;
};

// One participant's bidirectional stream: Hello first, then events and cursors in; the
// participant's outbox out.
class JoinReactor final
    : public DrivenReactor<grpc::ServerBidiReactor<v1::ClientMessage, v1::ServerMessage>> {
 public:
  using DrivenReactor::DrivenReactor;
  void start() {
    hello_deadline_.Set(std::chrono::system_clock::now() + kHelloTimeout,
                        [alive = alive_](bool fired) {
                          std::lock_guard lock(alive->mutex);
                          if (fired && alive->reactor)
                            alive->reactor->driver_.on_hello_deadline("the stream's start");
                        });
    StartRead(&in_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) return driver_.on_read_end();  // the client closed its side, or the call ended
    std::chrono::milliseconds pause{0};
    if (!driver_.on_message(in_, &pause)) return;
    if (pause.count() <= 0) return StartRead(&in_);
    // note: a participant over its work budget is read again once the budget has refilled;
    // meanwhile its flood waits in its own connection (HTTP/2 flow control) instead of
    // costing the server a read and a refusal per message
    paused_read_.Set(std::chrono::system_clock::now() + pause, [alive = alive_](bool fired) {
      std::lock_guard lock(alive->mutex);
      if (fired && alive->reactor && !alive->reactor->driver_.ending())
        alive->reactor->StartRead(&alive->reactor->in_);
    });
  }
  void OnDone() override {
    {
      std::lock_guard lock(alive_->mutex);
      alive_->reactor = nullptr;  // an alarm that fires later does nothing
    }
    DrivenReactor::OnDone();
  }

 private:
  // What the alarms' callbacks reach the reactor through: null once it is done.
  struct Alive {
    explicit Alive(JoinReactor* r) : reactor(r) {}
    std::mutex mutex;
    JoinReactor* reactor;
  };
  v1::ClientMessage in_;
  const std::shared_ptr<Alive> alive_ = std::make_shared<Alive>(this);
  // their destructors cancel them; a callback then sees no reactor
  grpc::Alarm paused_read_;
  grpc::Alarm hello_deadline_;
};

// A viewer's stream: the outbox of a participant with no events.
class WatchReactor final : public DrivenReactor<grpc::ServerWriteReactor<v1::ServerMessage>> {
 public:
  using DrivenReactor::DrivenReactor;
  void start(const v1::WatchRequest& request) { driver_.watch(request); }
};

}  // namespace

SculptService::SculptService(session::SessionRegistry& registry, const Access& access,
                             CreationLimit& creation_limit, telemetry::Registry* metrics,
                             std::chrono::milliseconds keepalive)
    : registry_(registry),
      access_(access),
      creation_limit_(creation_limit),
      metrics_(StreamMetrics::create(metrics)),
      keepalive_(keepalive) {
  if (metrics)
    metrics->gauge_fn("sculpt_streams_open", "Join and Watch streams in progress",
                      [open = open_streams_] { return static_cast<double>(open->load()); });
}

grpc::ServerUnaryReactor* SculptService::CreateSession(grpc::CallbackServerContext* context,
                                                       const v1::CreateSessionRequest* request,
                                                       v1::SessionInfo* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const bool limited = !access_.unlimited_creation(credentials_of(*context));
  const std::string address = peer_address(context->peer());
  if (limited) {
    if (grpc::Status s = creation_limit_.take(address); !s.ok()) {
      log(Level::kInfo, "create session refused",
          {{"code", "RESOURCE_EXHAUSTED"}, {"remote", address}, {"error", s.error_message()}});
      reactor->Finish(s);
      return reactor;
    }
  }
  // note: on the registry's creation thread, not this callback thread (registry.h)
  registry_.create_async(*request, [this, reactor, response, limited, address](
                                       engine::Status s, v1::SessionInfo info) {
    if (!s) {
      if (limited) creation_limit_.give_back(address);
      log(Level::kInfo, "create session refused",
          {{"code", engine::error_code_name(s.code())}, {"error", s.message()}});
    } else {
      *response = std::move(info);
    }
    reactor->Finish(to_grpc(s));
  });
  return reactor;
}

grpc::ServerUnaryReactor* SculptService::ListSessions(grpc::CallbackServerContext* context,
                                                      const v1::ListSessionsRequest*,
                                                      v1::ListSessionsResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  grpc::Status allowed = access_.check_list(credentials_of(*context));
  if (allowed.ok()) {
    for (const session::SessionSummary& s : registry_.list())
      *response->add_sessions() = session::to_session_info(s);
  }
  reactor->Finish(allowed);
  return reactor;
}

namespace {

// The session a unary call names, when `need` of it is allowed; else null, with the call
// finished with the refusal (INVALID_ARGUMENT for an id other than the routing key,
// NOT_FOUND, UNAUTHENTICATED, PERMISSION_DENIED).
std::shared_ptr<Session> authorized(session::SessionRegistry& registry, const Access& access,
                                    grpc::CallbackServerContext* context,
                                    grpc::ServerUnaryReactor* reactor, const std::string& id,
                                    Need need) {
  if (grpc::Status s =
          check_routing_key(routing_key(*context), id, std::string("metadata ") + kSessionMetadata);
      !s.ok()) {
    reactor->Finish(s);
    return nullptr;
  }
  session::Lookup found = registry.lookup(id);
  if (!found.session) {
    if (!found.owner_address.empty())
      context->AddTrailingMetadata(kOwnerMetadata, found.owner_address);
    reactor->Finish(lookup_failure(id, found.status));
    return nullptr;
  }
  std::shared_ptr<Session> session = std::move(found.session);
  if (grpc::Status s = access.check(*session, credentials_of(*context), need); !s.ok()) {
    reactor->Finish(s);
    return nullptr;
  }
  return session;
}

}  // namespace

grpc::ServerUnaryReactor* SculptService::GetSession(grpc::CallbackServerContext* context,
                                                    const v1::GetSessionRequest* request,
                                                    v1::SessionInfo* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const std::shared_ptr<Session> session =
      authorized(registry_, access_, context, reactor, request->session_id(), Need::kView);
  if (!session) return reactor;
  session->describe([reactor, response](v1::SessionInfo info) {
    *response = std::move(info);
    reactor->Finish(grpc::Status::OK);
  });
  return reactor;
}

grpc::ServerUnaryReactor* SculptService::Export(grpc::CallbackServerContext* context,
                                                const v1::ExportRequest* request,
                                                v1::ExportResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const std::shared_ptr<Session> session =
      authorized(registry_, access_, context, reactor, request->session_id(), Need::kView);
  if (!session) return reactor;
  session->export_mesh(request->format(),
                       [reactor, response](engine::Status s, v1::ExportResponse out) {
                         if (s) *response = std::move(out);
                         reactor->Finish(to_grpc(s));
                       });
  return reactor;
}

grpc::ServerUnaryReactor* SculptService::DeleteSession(grpc::CallbackServerContext* context,
                                                       const v1::DeleteSessionRequest* request,
                                                       v1::DeleteSessionResponse*) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const std::shared_ptr<Session> session =
      authorized(registry_, access_, context, reactor, request->session_id(), Need::kEdit);
  if (!session) return reactor;
  registry_.remove(session->id(), [reactor](engine::Status s) { reactor->Finish(to_grpc(s)); });
  return reactor;
}

grpc::ServerBidiReactor<v1::ClientMessage, v1::ServerMessage>* SculptService::Join(
    grpc::CallbackServerContext* context) {
  auto* reactor =
      new JoinReactor(registry_, access_, *context, metrics_, open_streams_, keepalive_);
  reactor->start();
  return reactor;
}

grpc::ServerWriteReactor<v1::ServerMessage>* SculptService::Watch(
    grpc::CallbackServerContext* context, const v1::WatchRequest* request) {
  auto* reactor =
      new WatchReactor(registry_, access_, *context, metrics_, open_streams_, keepalive_);
  reactor->start(*request);
  return reactor;
}

}  // namespace sculpt::net
