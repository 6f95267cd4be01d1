#include "net/websocket_join.h"

#include <deque>
#include <memory>
#include <utility>
#include <vector>

#include "net/grpc_service.h"  // kMaxDisplayNameBytes
#include "telemetry/log.h"

namespace sculpt::net {

using session::Participant;
using session::Session;
using telemetry::Level;
using telemetry::log;

namespace {

// gRPC status code numbers (grpc::StatusCode) and names
constexpr int kOk = 0;
constexpr int kUnknown = 2;
constexpr int kInvalidArgument = 3;
constexpr int kDeadlineExceeded = 4;
constexpr int kNotFound = 5;
constexpr int kInternal = 13;
constexpr int kUnavailable = 14;
constexpr int kDataLoss = 15;

const char* grpc_code_name(int code) {
  static constexpr const char* kNames[] = {"OK",
                                           "CANCELLED",
                                           "UNKNOWN",
                                           "INVALID_ARGUMENT",
                                           "DEADLINE_EXCEEDED",
                                           "NOT_FOUND",
                                           "ALREADY_EXISTS",
                                           "PERMISSION_DENIED",
                                           "RESOURCE_EXHAUSTED",
                                           "FAILED_PRECONDITION",
                                           "ABORTED",
                                           "OUT_OF_RANGE",
                                           "UNIMPLEMENTED",
                                           "INTERNAL",
                                           "UNAVAILABLE",
                                           "DATA_LOSS",
                                           "UNAUTHENTICATED"};
  if (code < 0 || code >= static_cast<int>(std::size(kNames))) return "UNKNOWN";
  return kNames[code];
}

struct Metrics {
  telemetry::Counter& bytes_out;
  telemetry::Counter& messages_out;
  telemetry::Counter& streams;
  // note: the same series (name and help) as the gRPC service's
  explicit Metrics(telemetry::Registry& r)
      : bytes_out(r.counter("sculpt_bytes_out_total", "Bytes of stream messages sent to clients")),
        messages_out(r.counter("sculpt_messages_out_total", "Stream messages sent to clients")),
        streams(r.counter("sculpt_streams_total", "Join and Watch streams opened")) {}
};

// One browser participant: the twin of grpc_service.cpp's JoinReactor and Pump. Every
// member is touched on the WebSocket's strand only (callbacks and posts), except that the
// outbox's wake (on the session's strand) only posts to it.
class WsJoin : public std::enable_shared_from_this<WsJoin> {
 public:
  WsJoin(session::SessionRegistry& registry, std::shared_ptr<Metrics> metrics,
         std::shared_ptr<WebSocket> ws)
      : registry_(registry), metrics_(std::move(metrics)), ws_(std::move(ws)) {}

  void open() {
    if (metrics_) metrics_->streams.inc();
    // note: the callbacks hold this object; the WebSocket drops them after on_closed
    auto self = shared_from_this();
    ws_->start({.on_message = [self](std::string&& m, bool binary) { self->on_message(m, binary); },
                .on_sent =
                    [self] {
                      self->writing_ = false;
                      self->pump();
                    },
                .on_closed = [self](std::uint16_t, const std::string&) { self->on_closed(); }});
  }

 private:
  void on_message(const std::string& bytes, bool binary) {
    if (done_) return;
    if (!binary) {
      end(kCloseUnsupportedData,
          ws_close_reason(kInvalidArgument,
                          "binary messages only: one serialized sculpt.v1.ClientMessage each"));
      return;
    }
    if (!in_.ParseFromString(bytes)) {
      end(kClosePolicy,
          ws_close_reason(kInvalidArgument, "not a serialized sculpt.v1.ClientMessage"));
      return;
    }
    if (!participant_) {
      hello();
      return;
    }
    session_->submit(participant_, in_);
  }

  void hello() {
    if (!in_.has_hello()) {
      return refuse(kInvalidArgument, "the first message of a Join stream must be a Hello");
    }
    const v1::Hello& h = in_.hello();
    if (h.display_name().empty() || h.display_name().size() > kMaxDisplayNameBytes) {
      return refuse(kInvalidArgument, "display name must be 1.." +
                                          std::to_string(kMaxDisplayNameBytes) + " bytes, got " +
                                          std::to_string(h.display_name().size()));
    }
    if (!registry_.accepting()) return refuse(kUnavailable, "server shutting down");
    session_ = registry_.find(h.session_id());
    if (!session_) return refuse(kNotFound, "no session '" + h.session_id().substr(0, 80) + "'");
    participant_ = session_->join(h.display_name(), h.resume_after_seq(), /*viewer=*/false);
    if (!participant_) return refuse(kUnavailable, "server shutting down");
    log(Level::kDebug, "websocket join",
        {{"remote", ws_->remote()},
         {"session", h.session_id()},
         {"participant", participant_->id()}});
    participant_->outbox().set_wake([weak = weak_from_this()] {
      if (auto self = weak.lock()) self->ws_->post([self] { self->pump(); });
    });
    pump();
  }

  // An error before the participant exists: a close frame, nothing joined.
  void refuse(int code, const std::string& message) {
    end(ws_close_code(code), ws_close_reason(code, message));
  }

  // Takes the next message and starts writing it, or closes once the outbox is closed and
  // drained. At most one write in flight.
  void pump() {
    if (writing_ || done_ || !participant_) return;
    if (queue_.empty()) {
      std::vector<v1::ServerMessage> batch;
      if (participant_->outbox().take(batch))
        for (v1::ServerMessage& m : batch) queue_.push_back(std::move(m));
    }
    if (queue_.empty()) {
      int code = 0;
      std::string message;
      if (!participant_->outbox().finished(&code, &message)) return;
      end(ws_close_code(code), ws_close_reason(code, code == kOk ? "left" : message));
      return;
    }
    std::string bytes;
    queue_.front().SerializeToString(&bytes);
    queue_.pop_front();
    if (metrics_) {
      metrics_->bytes_out.add(static_cast<std::uint64_t>(bytes.size()));
      metrics_->messages_out.inc();
    }
    writing_ = true;
    ws_->send(std::move(bytes));
  }

  // We end the connection (the participant, if any, leaves when the close completes).
  void end(std::uint16_t code, std::string reason) {
    if (done_) return;
    done_ = true;
    queue_.clear();
    ws_->close(code, std::move(reason));
  }

  void on_closed() {
    done_ = true;
    queue_.clear();
    if (!participant_ || left_) return;
    left_ = true;
    // note: no wake after this returns; then the session ends our stroke and closes the outbox
    participant_->outbox().clear_wake();
    session_->leave(participant_);
  }

  session::SessionRegistry& registry_;
  const std::shared_ptr<Metrics> metrics_;
  const std::shared_ptr<WebSocket> ws_;
  v1::ClientMessage in_;
  std::shared_ptr<Session> session_;
  std::shared_ptr<Participant> participant_;
  std::deque<v1::ServerMessage> queue_;  // at most one taken batch
  bool writing_ = false;
  bool done_ = false;  // closing or closed: nothing more is sent or handled
  bool left_ = false;
};

}  // namespace

std::uint16_t ws_close_code(int grpc_code) {
  switch (grpc_code) {
    case kOk:
      return kCloseNormal;
    case kUnavailable:
      return kCloseTryAgain;
    case kUnknown:
    case kDeadlineExceeded:
    case kInternal:
    case kDataLoss:
      return kCloseInternal;
    default:
      return kClosePolicy;
  }
}

std::string ws_close_reason(int grpc_code, const std::string& message) {
  return truncate_utf8(std::to_string(grpc_code) + " " + grpc_code_name(grpc_code) + ": " +
                       message);
}

WebSocketHandler join_endpoint(session::SessionRegistry& registry, telemetry::Registry* metrics) {
  auto shared_metrics = metrics ? std::make_shared<Metrics>(*metrics) : nullptr;
  return [&registry, shared_metrics](std::shared_ptr<WebSocket> ws) {
    std::make_shared<WsJoin>(registry, shared_metrics, std::move(ws))->open();
  };
}

}  // namespace sculpt::net
