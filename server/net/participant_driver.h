#pragma once
// ParticipantDriver: one participant's (or viewer's) stream, whatever transport carries it.
// The gRPC Join and Watch streams (net/grpc_service.h) and the browser's WebSocket
// (net/websocket_join.h) are thin adapters over it; a third transport is one more adapter,
// not a copy of this protocol.
//
// In (a Join): the first message must be a Hello (display name 1..kMaxDisplayNameBytes
// bytes, an existing session, a server that accepts, credentials that open it: net/access.h,
// the transport's own or else Hello.key; the session the transport was routed by, when it
// carried a routing key: net/routing.h); it joins the session, as a sculptor with the
// editor key, read-only (a viewer: every event refused) with the viewer key, and every later
// message goes to it (Session::submit, which validates events). A Watch joins a viewer
// (either key) and reads nothing.
// Out: the participant's Outbox (session/outbox.h), one message at a time: when a write
// completes the driver takes whatever the outbox holds by then, so a slow reader gets
// coalesced updates and never holds up the session. Once the outbox is closed and drained
// the stream ends with its status (OK when the participant left); an error before the
// participant exists ends the stream at once, with nothing joined.
//
// Statuses are gRPC statuses, the wire's vocabulary (net/status.h); each transport renders
// them its own way (the WebSocket as a close frame).
//
// Threading: every method may be called from any thread. The driver calls its Transport
// without holding its lock: start_write() from whichever thread pumps (a transport callback
// or the session's strand, through the outbox's wake), finish() once and only with no write
// in flight. Lifetime: the transport calls on_done() once none of its other calls is
// running and it can take no more; no call into the transport starts after on_done()
// returns, and the driver may then be destroyed.

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstddef>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "net/access.h"
#include "session/registry.h"
#include "telemetry/metrics.h"

namespace sculpt::net {

inline constexpr std::size_t kMaxDisplayNameBytes = session::kMaxDisplayNameBytes;
// How long a Join may go without its first message (the Hello), on every transport: a
// stream that never says Hello would otherwise hold its connection for good.
inline constexpr std::chrono::milliseconds kHelloTimeout{10'000};
// The largest Join message (a serialized ClientMessage), as on /ws (WebSocketOptions): an
// event or a cursor takes under 100 bytes. gRPC's own receive limit must stay at the upload
// size for CreateSession (it is per server, not per method), so the driver checks this.
inline constexpr std::size_t kMaxJoinMessageBytes = std::size_t{1} << 20;

// The stream series every transport counts in (the same names and help, so one series).
struct StreamMetrics {
  telemetry::Counter& bytes_out;     // sculpt_bytes_out_total
  telemetry::Counter& messages_out;  // sculpt_messages_out_total
  telemetry::Counter& streams;       // sculpt_streams_total
  explicit StreamMetrics(telemetry::Registry& registry);
  // Null without a registry.
  static std::shared_ptr<StreamMetrics> create(telemetry::Registry* registry);
};

class ParticipantDriver {
 public:
  // What a transport gives the driver.
  class Transport {
   public:
    virtual ~Transport() = default;
    // Starts writing `message` (valid until on_write_done()). At most one in flight.
    virtual void start_write(const v1::ServerMessage& message) = 0;
    // Ends the stream with `status`: once, with no write in flight.
    virtual void finish(const grpc::Status& status) = 0;
    // The peer's address, for log lines.
    virtual std::string peer() const = 0;
    // Before a finish(): the advertised address of the replica that serves the session, for
    // the client (gRPC trailing metadata x-sculpt-owner); a transport without trailers
    // ignores it (the status message names the replica too).
    virtual void set_owner_hint(const std::string& address) { (void)address; }
  };

  // `registry`, `access` and `transport` outlive the driver; `credentials` are what the
  // transport carried (gRPC metadata; none on the WebSocket); `metrics` may be null. Counts
  // a stream.
  ParticipantDriver(session::SessionRegistry& registry, const Access& access,
                    Credentials credentials, Transport& transport,
                    std::shared_ptr<StreamMetrics> metrics);
  ParticipantDriver(const ParticipantDriver&) = delete;
  ParticipantDriver& operator=(const ParticipantDriver&) = delete;

  // A Join's message from the client: the Hello first, then events and cursors. A message
  // above kMaxJoinMessageBytes ends the stream with RESOURCE_EXHAUSTED. Returns false once
  // the stream is ending (nothing more need be read). `*pause` (when given) gets how long
  // the transport should wait before it reads the next message (Session::submit: the
  // participant is over its work budget); a transport that cannot wait reads on.
  bool on_message(const v1::ClientMessage& message, std::chrono::milliseconds* pause = nullptr);
  // A Join's transport calls it kHelloTimeout after the stream opened: with no message
  // received yet, the stream ends with INVALID_ARGUMENT ("no Hello within 10 s of `opened`",
  // e.g. "the upgrade"); otherwise nothing happens.
  void on_hello_deadline(const std::string& opened);
  // A Join's client ended its side: the participant leaves (the stream ends once its outbox
  // drains); before a Hello the stream ends with INVALID_ARGUMENT.
  void on_read_end();
  // A Watch: joins a viewer of the request's session.
  void watch(const v1::WatchRequest& request);
  // The routing key the transport carried (gRPC metadata x-sculpt-session, /ws?session=;
  // net/routing.h), said in `carrier`: a Hello or Watch naming another session then ends
  // the stream with INVALID_ARGUMENT. Before the Hello (or watch()); empty: no check.
  void expect_session(std::string routing_key, std::string carrier);
  // Writes a KeepAlive message when the participant has joined, nothing was written for
  // `idle` and no write is in flight (net/stream_keepalive.h calls it).
  void keep_alive(std::chrono::milliseconds idle);

  // The write in flight finished; `ok` false: the stream is broken, it ends (CANCELLED).
  void on_write_done(bool ok);
  // The call was cancelled: the participant leaves and the stream ends with CANCELLED.
  void on_cancel();
  // Ends the stream with `status` (a transport's own error, e.g. a malformed frame): at
  // once, or when the write in flight completes. Later ends are ignored.
  void fail(const grpc::Status& status);
  // True once the stream is ending: further messages are ignored.
  bool ending() const;
  // The transport is done (see above); the participant, if any, leaves.
  void on_done();

 private:
  bool hello(const v1::ClientMessage& message);
  // The session the Hello or Watch names, or null with the stream failed with the reason.
  std::shared_ptr<session::Session> find_session(const std::string& id);
  // The participant joined: its outbox wakes the pump from now on.
  void attach(std::shared_ptr<session::Session> session,
              std::shared_ptr<session::Participant> participant);
  // Starts the next write, or ends the stream once the outbox is closed and drained.
  void pump();
  void leave();
  bool ending_locked() const { return finished_ || pending_finish_.has_value(); }

  session::SessionRegistry& registry_;
  const Access& access_;
  const Credentials credentials_;
  const std::shared_ptr<StreamMetrics> metrics_;
  mutable std::mutex mutex_;
  Transport* transport_;  // null after on_done()
  std::shared_ptr<session::Session> session_;
  std::shared_ptr<session::Participant> participant_;
  std::deque<v1::ServerMessage> queue_;  // at most one taken batch
  v1::ServerMessage current_;            // the message being written
  bool writing_ = false;
  bool finished_ = false;                       // transport->finish() called (or on_done)
  std::optional<grpc::Status> pending_finish_;  // an end waiting for the write in flight
  bool left_ = false;
  bool first_message_ = false;  // a Join's first message arrived (a Hello or not)
  std::string routing_key_;     // expect_session()
  std::string routing_carrier_;
  std::chrono::steady_clock::time_point last_write_ = std::chrono::steady_clock::now();
};

}  // namespace sculpt::net
