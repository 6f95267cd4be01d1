#include "net/websocket_join.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <memory>
#include <utility>

#include "net/participant_driver.h"
#include "net/routing.h"
#include "net/status.h"

namespace sculpt::net {

namespace {

// the shortest Hello.keepalive_ms honoured
constexpr std::chrono::milliseconds kMinKeepAlive{250};

// One browser participant: the WebSocket as the transport of a ParticipantDriver. The
// WebSocket's callbacks hold this object until the connection has ended; every WebSocket
// call runs on its strand (posted there when the driver calls from the session's strand).
class WsJoin : public std::enable_shared_from_this<WsJoin>, private ParticipantDriver::Transport {
 public:
  WsJoin(session::SessionRegistry& registry, const Access& access,
         std::shared_ptr<StreamMetrics> metrics, std::shared_ptr<WebSocket> ws)
      : ws_(std::move(ws)), driver_(registry, access, Credentials{}, *this, std::move(metrics)) {}

  void open() {
    const std::string_view target = ws_->target();
    const std::size_t q = target.find('?');
    if (q != std::string_view::npos)
      driver_.expect_session(query_param(target.substr(q + 1), kSessionQueryParam),
                             std::string("/ws?") + kSessionQueryParam + "=");
    // note: the callbacks hold this object; the WebSocket drops them after on_closed
    auto self = shared_from_this();
    ws_->start(
        {.on_message = [self](std::string&& m, bool binary) { self->on_message(m, binary); },
         .on_sent = [self] { self->driver_.on_write_done(true); },
         .on_closed = [self](std::uint16_t, const std::string&) { self->driver_.on_done(); }});
    ws_->after(kHelloTimeout, [self] { self->driver_.on_hello_deadline("the upgrade"); });
  }

 private:
  void on_message(const std::string& bytes, bool binary) {
    if (driver_.ending()) return;
    if (!binary) {
      close_code_ = kCloseUnsupportedData;
      return driver_.fail(
          grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                       "binary messages only: one serialized sculpt.v1.ClientMessage each"));
    }
    if (!in_.ParseFromString(bytes)) {
      return driver_.fail(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                       "not a serialized sculpt.v1.ClientMessage"));
    }
    const bool first = !saw_message_;
    saw_message_ = true;
    driver_.on_message(in_);
    // note: after the Hello the connection's one timer is free (the Hello deadline is past)
    if (first && in_.has_hello() && in_.hello().keepalive_ms() > 0)
      tick_keepalive(
          std::max(kMinKeepAlive, std::chrono::milliseconds(in_.hello().keepalive_ms())));
  }

  // Hello.keepalive_ms: a KeepAlive whenever nothing was written for `idle`; the check runs
  // every idle / 2, so the stream is silent for at most 1.5 x idle (until the connection ends)
  void tick_keepalive(std::chrono::milliseconds idle) {
    ws_->after(idle / 2, [self = shared_from_this(), idle] {
      if (self->driver_.ending()) return;
      self->driver_.keep_alive(idle);
      self->tick_keepalive(idle);
    });
  }

  void start_write(const v1::ServerMessage& message) override {
    // note: `message` stays put until on_write_done, which on_sent (after this) calls
    ws_->post([self = shared_from_this(), m = &message] {
      std::string bytes;
      m->SerializeToString(&bytes);
      self->ws_->send(std::move(bytes));
    });
  }

  void finish(const grpc::Status& status) override {
    const int code = static_cast<int>(status.error_code());
    const std::uint16_t own = close_code_;
    const std::uint16_t close_code = own ? own : ws_close_code(code);
    ws_->post([self = shared_from_this(), close_code,
               reason = ws_close_reason(code, status.error_message())]() mutable {
      self->ws_->close(close_code, std::move(reason));
    });
  }

  std::string peer() const override { return ws_->remote(); }

  const std::shared_ptr<WebSocket> ws_;
  ParticipantDriver driver_;
  v1::ClientMessage in_;
  bool saw_message_ = false;  // strand only
  // a transport error's own close code (0: from the status); set on the strand, read by
  // finish() on whichever thread ends the stream
  std::atomic<std::uint16_t> close_code_{0};
};

}  // namespace

WebSocketHandler join_endpoint(session::SessionRegistry& registry, const Access& access,
                               telemetry::Registry* metrics) {
  auto shared_metrics = StreamMetrics::create(metrics);
  return [&registry, &access, shared_metrics](std::shared_ptr<WebSocket> ws) {
    std::make_shared<WsJoin>(registry, access, shared_metrics, std::move(ws))->open();
  };
}

}  // namespace sculpt::net
