#include "net/grpc_service.h"

#include <deque>
#include <mutex>

#include "telemetry/log.h"

namespace sculpt::net {

using session::Participant;
using session::Session;
using telemetry::Level;
using telemetry::log;

struct SculptService::Metrics {
  telemetry::Counter& bytes_out;
  telemetry::Counter& messages_out;
  telemetry::Counter& streams;
  explicit Metrics(telemetry::Registry& r)
      : bytes_out(r.counter("sculpt_bytes_out_total", "Bytes of stream messages sent to clients")),
        messages_out(r.counter("sculpt_messages_out_total", "Stream messages sent to clients")),
        streams(r.counter("sculpt_streams_total", "Join and Watch streams opened")) {}
};

grpc::Status to_grpc(const engine::Status& status) {
  if (status) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(session::grpc_code(status.code())),
                      status.message());
}

namespace {

grpc::Status invalid(std::string message) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, std::move(message));
}

grpc::Status unknown_session(const std::string& id) {
  return grpc::Status(grpc::StatusCode::NOT_FOUND, "no session '" + id.substr(0, 80) + "'");
}

grpc::Status shutting_down() {
  return grpc::Status(grpc::StatusCode::UNAVAILABLE, "server shutting down");
}

// Writes a participant's outbox to a stream, one message at a time, and finishes the
// stream once the outbox is closed and drained. `Reactor` is a ServerBidiReactor or a
// ServerWriteReactor. Shared with the outbox's wake callback (weakly), so a wake racing
// with the end of the call finds the pump detached instead of a deleted reactor.
template <class Reactor>
class Pump {
 public:
  Pump(Reactor* reactor, std::shared_ptr<Participant> participant,
       std::shared_ptr<SculptService::Metrics> metrics)
      : reactor_(reactor), participant_(std::move(participant)), metrics_(std::move(metrics)) {}

  // Takes the next message and starts writing it, or finishes the stream when the outbox
  // is closed and empty. At most one write is in flight; no lock is held while gRPC runs.
  void pump() {
    std::unique_lock lock(mutex_);
    if (writing_ || finished_ || !reactor_) return;
    if (queue_.empty()) {
      std::vector<v1::ServerMessage> batch;
      if (participant_->outbox().take(batch))
        for (v1::ServerMessage& m : batch) queue_.push_back(std::move(m));
    }
    if (queue_.empty()) {
      int code = 0;
      std::string message;
      if (!participant_->outbox().finished(&code, &message)) return;
      finished_ = true;
      Reactor* r = reactor_;
      lock.unlock();
      r->Finish(grpc::Status(static_cast<grpc::StatusCode>(code), code ? message : ""));
      return;
    }
    current_ = std::move(queue_.front());
    queue_.pop_front();
    writing_ = true;
    if (metrics_) {
      metrics_->bytes_out.add(static_cast<std::uint64_t>(current_.ByteSizeLong()));
      metrics_->messages_out.inc();
    }
    Reactor* r = reactor_;
    lock.unlock();
    r->StartWrite(&current_);
  }

  void write_done(bool ok) {
    {
      std::lock_guard lock(mutex_);
      writing_ = false;
      if (!ok) {
        // the client is gone (or cancelled): nothing more can be written
        queue_.clear();
        broken_ = true;
      }
    }
    if (broken_) {
      finish(grpc::Status(grpc::StatusCode::CANCELLED, "stream broken"));
      return;
    }
    pump();
  }

  // Ends the stream now with `status` (once no write is in flight; else when it completes).
  void finish(const grpc::Status& status) {
    std::unique_lock lock(mutex_);
    if (finished_ || !reactor_) return;
    if (writing_) {
      broken_ = true;  // write_done comes back here
      return;
    }
    finished_ = true;
    Reactor* r = reactor_;
    lock.unlock();
    r->Finish(status);
  }

  void detach() {
    std::lock_guard lock(mutex_);
    reactor_ = nullptr;
  }

 private:
  std::mutex mutex_;
  Reactor* reactor_;
  const std::shared_ptr<Participant> participant_;
  const std::shared_ptr<SculptService::Metrics> metrics_;
  std::deque<v1::ServerMessage> queue_;  // at most one taken batch
  v1::ServerMessage current_;
  bool writing_ = false;
  bool finished_ = false;
  bool broken_ = false;
};

template <class Reactor>
void connect(const std::shared_ptr<Pump<Reactor>>& pump,
             const std::shared_ptr<Participant>& participant) {
  participant->outbox().set_wake([weak = std::weak_ptr<Pump<Reactor>>(pump)] {
    if (auto p = weak.lock()) p->pump();
  });
}

// One participant's bidirectional stream: Hello first, then events and cursors in; the
// participant's outbox out.
class JoinReactor final : public grpc::ServerBidiReactor<v1::ClientMessage, v1::ServerMessage> {
 public:
  JoinReactor(session::SessionRegistry& registry, std::shared_ptr<SculptService::Metrics> metrics,
              std::shared_ptr<std::atomic<int>> open_streams)
      : registry_(registry), metrics_(std::move(metrics)), open_streams_(std::move(open_streams)) {
    ++*open_streams_;
    if (metrics_) metrics_->streams.inc();
    StartRead(&in_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // the client closed its side, or the call ended
      if (participant_) {
        leave();
      } else {
        finish_early(invalid("the stream ended before a Hello"));
      }
      return;
    }
    if (!participant_) {
      if (!hello()) return;
    } else {
      session_->submit(participant_, in_);
    }
    StartRead(&in_);
  }

  void OnWriteDone(bool ok) override { pump_->write_done(ok); }

  void OnCancel() override {
    if (participant_) {
      leave();
      pump_->finish(grpc::Status::CANCELLED);
    } else {
      finish_early(grpc::Status::CANCELLED);
    }
  }

  void OnDone() override {
    if (pump_) {
      pump_->detach();
      participant_->outbox().clear_wake();
    }
    leave();
    --*open_streams_;
    delete this;
  }

 private:
  bool hello() {
    if (!in_.has_hello()) {
      finish_early(invalid("the first message of a Join stream must be a Hello"));
      return false;
    }
    const v1::Hello& h = in_.hello();
    if (h.display_name().empty() || h.display_name().size() > kMaxDisplayNameBytes) {
      finish_early(invalid("display name must be 1.." + std::to_string(kMaxDisplayNameBytes) +
                           " bytes, got " + std::to_string(h.display_name().size())));
      return false;
    }
    if (!registry_.accepting()) {
      finish_early(shutting_down());
      return false;
    }
    session_ = registry_.find(h.session_id());
    if (!session_) {
      finish_early(unknown_session(h.session_id()));
      return false;
    }
    participant_ = session_->join(h.display_name(), h.resume_after_seq(), /*viewer=*/false);
    if (!participant_) {
      finish_early(shutting_down());
      return false;
    }
    pump_ = std::make_shared<Pump<JoinReactor>>(this, participant_, metrics_);
    connect(pump_, participant_);
    return true;
  }

  void leave() {
    std::lock_guard lock(mutex_);
    if (left_ || !participant_) return;
    left_ = true;
    session_->leave(participant_);  // closes the outbox: the pump finishes the stream
  }

  void finish_early(const grpc::Status& status) {
    std::lock_guard lock(mutex_);
    if (finished_early_) return;
    finished_early_ = true;
    Finish(status);
  }

  session::SessionRegistry& registry_;
  const std::shared_ptr<SculptService::Metrics> metrics_;
  const std::shared_ptr<std::atomic<int>> open_streams_;
  v1::ClientMessage in_;
  std::shared_ptr<Session> session_;
  std::shared_ptr<Participant> participant_;
  std::shared_ptr<Pump<JoinReactor>> pump_;
  std::mutex mutex_;
  bool left_ = false;
  bool finished_early_ = false;
};

// A viewer's stream: the outbox of a participant with no events.
class WatchReactor final : public grpc::ServerWriteReactor<v1::ServerMessage> {
 public:
  WatchReactor(session::SessionRegistry& registry, const v1::WatchRequest& request,
               std::shared_ptr<SculptService::Metrics> metrics,
               std::shared_ptr<std::atomic<int>> open_streams)
      : metrics_(std::move(metrics)), open_streams_(std::move(open_streams)) {
    ++*open_streams_;
    if (metrics_) metrics_->streams.inc();
    if (!registry.accepting()) {
      Finish(shutting_down());
      return;
    }
    session_ = registry.find(request.session_id());
    if (!session_) {
      Finish(unknown_session(request.session_id()));
      return;
    }
    participant_ = session_->join("viewer", request.resume_after_seq(), /*viewer=*/true);
    if (!participant_) {
      Finish(shutting_down());
      return;
    }
    pump_ = std::make_shared<Pump<WatchReactor>>(this, participant_, metrics_);
    connect(pump_, participant_);
  }

  void OnWriteDone(bool ok) override { pump_->write_done(ok); }

  void OnCancel() override {
    if (!pump_) return;
    leave();
    pump_->finish(grpc::Status::CANCELLED);
  }

  void OnDone() override {
    if (pump_) {
      pump_->detach();
      participant_->outbox().clear_wake();
      leave();
    }
    --*open_streams_;
    delete this;
  }

 private:
  void leave() {
    std::lock_guard lock(mutex_);
    if (left_) return;
    left_ = true;
    session_->leave(participant_);
  }

  const std::shared_ptr<SculptService::Metrics> metrics_;
  const std::shared_ptr<std::atomic<int>> open_streams_;
  std::shared_ptr<Session> session_;
  std::shared_ptr<Participant> participant_;
  std::shared_ptr<Pump<WatchReactor>> pump_;
  std::mutex mutex_;
  bool left_ = false;
};

}  // namespace

SculptService::SculptService(session::SessionRegistry& registry, telemetry::Registry* metrics)
    : registry_(registry), metrics_(metrics ? std::make_shared<Metrics>(*metrics) : nullptr) {
  if (metrics)
    metrics->gauge_fn("sculpt_streams_open", "Join and Watch streams in progress",
                      [open = open_streams_] { return static_cast<double>(open->load()); });
}

grpc::ServerUnaryReactor* SculptService::CreateSession(grpc::CallbackServerContext* context,
                                                       const v1::CreateSessionRequest* request,
                                                       v1::SessionInfo* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const engine::Status s = registry_.create(*request, response);
  if (!s)
    log(Level::kInfo, "create session refused",
        {{"code", engine::error_code_name(s.code())}, {"error", s.message()}});
  reactor->Finish(to_grpc(s));
  return reactor;
}

grpc::ServerUnaryReactor* SculptService::ListSessions(grpc::CallbackServerContext* context,
                                                      const v1::ListSessionsRequest*,
                                                      v1::ListSessionsResponse* response) {
  for (const session::SessionSummary& s : registry_.list())
    *response->add_sessions() = session::to_session_info(s);
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

grpc::ServerUnaryReactor* SculptService::GetSession(grpc::CallbackServerContext* context,
                                                    const v1::GetSessionRequest* request,
                                                    v1::SessionInfo* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const std::shared_ptr<Session> session = registry_.find(request->session_id());
  if (!session) {
    reactor->Finish(unknown_session(request->session_id()));
    return reactor;
  }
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
  const std::shared_ptr<Session> session = registry_.find(request->session_id());
  if (!session) {
    reactor->Finish(unknown_session(request->session_id()));
    return reactor;
  }
  session->export_mesh(request->format(),
                       [reactor, response](engine::Status s, v1::ExportResponse out) {
                         if (s) *response = std::move(out);
                         reactor->Finish(to_grpc(s));
                       });
  return reactor;
}

grpc::ServerBidiReactor<v1::ClientMessage, v1::ServerMessage>* SculptService::Join(
    grpc::CallbackServerContext*) {
  return new JoinReactor(registry_, metrics_, open_streams_);
}

grpc::ServerWriteReactor<v1::ServerMessage>* SculptService::Watch(
    grpc::CallbackServerContext*, const v1::WatchRequest* request) {
  return new WatchReactor(registry_, *request, metrics_, open_streams_);
}

}  // namespace sculpt::net
