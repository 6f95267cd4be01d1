#pragma once
// WebSocket: one accepted WebSocket connection (RFC 6455, Boost.Beast), the transport an
// endpoint of HttpServer (net/http_server.h) gets once the upgrade handshake is done. The
// sculpting endpoint on it is net/websocket_join.h.
//
//   WebSocketRoutes routes{{"/echo", [](std::shared_ptr<WebSocket> ws) {
//     WebSocket* raw = ws.get();
//     ws->start({.on_message = [raw](std::string&& m, bool) { raw->send(std::move(m)); },
//                .on_sent = [] {},
//                .on_closed = [ws](std::uint16_t, const std::string&) mutable { ws.reset(); }});
//   }}};
//
// Messages, not frames: an incoming message (however fragmented) arrives whole, at most
// WebSocketOptions::max_message_bytes (a larger one closes the connection with 1009 and the
// reason "message too big: above N bytes", once N + 1 of its bytes have arrived); outgoing
// messages are binary. Every close frame the server sends carries a reason. Pings from the peer are
// answered by Beast, and the server pings an idle peer (idle_timeout / 2) and drops it when no
// answer comes in time.
//
// Threading: every callback runs on the connection's strand (an io thread of the server).
// start(), send() and close() must be called on that strand: from the WebSocketHandler,
// from a callback, or inside post(). post() may be called from any thread.
//
// Lifetime: the connection keeps itself alive while it has an operation pending; what the
// callbacks capture is released after on_closed has run (so a callback may hold a
// shared_ptr to the object that holds the WebSocket without leaking it).

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace sculpt::net {

// RFC 6455 section 7.4.1 close codes used here.
inline constexpr std::uint16_t kCloseNormal = 1000;
inline constexpr std::uint16_t kCloseUnsupportedData = 1003;  // e.g. a text frame
inline constexpr std::uint16_t kCloseAbnormal = 1006;         // never sent: the connection dropped
inline constexpr std::uint16_t kClosePolicy = 1008;
inline constexpr std::uint16_t kCloseTooBig = 1009;
inline constexpr std::uint16_t kCloseInternal = 1011;
inline constexpr std::uint16_t kCloseTryAgain = 1013;
// A close frame's reason is at most 123 bytes (RFC 6455 section 5.5).
inline constexpr std::size_t kMaxCloseReasonBytes = 123;

struct WebSocketOptions {
  std::size_t max_message_bytes = std::size_t{1} << 20;  // incoming; larger -> close 1009
  std::chrono::milliseconds handshake_timeout{30'000};   // the opening and closing handshakes
  std::chrono::milliseconds idle_timeout{60'000};        // silence (after a ping) -> dropped
  // Origins besides the server's own whose pages may open a WebSocket, exactly as browsers
  // send them ("https://sculpt.example.org"; compared case-insensitively). The upgrade
  // request's Origin is checked by HttpServer before the handshake (http_server.h).
  std::vector<std::string> allowed_origins;
  // Headers of the upgrade response (HttpServer puts HttpServerOptions::headers here).
  std::vector<std::pair<std::string, std::string>> response_headers;
};

class WebSocket {
 public:
  struct Callbacks {
    // One whole incoming message; `binary` false for a text message.
    std::function<void(std::string&& message, bool binary)> on_message;
    // The message of the last send() is written: send() may be called again.
    std::function<void()> on_sent;
    // Once, at the end, whatever ended it: the peer's close code and reason when the peer
    // closed, ours when we did, kCloseAbnormal (empty reason) when the connection dropped.
    std::function<void(std::uint16_t code, const std::string& reason)> on_closed;
  };

  virtual ~WebSocket() = default;

  // Starts reading. Once; until then no message is read (the peer's frames wait).
  virtual void start(Callbacks callbacks) = 0;
  // Sends one binary message. At most one in flight: call again after on_sent. Ignored once
  // close() was called or the connection ended.
  virtual void send(std::string message) = 0;
  // Sends a close frame with `code` and `reason` (cut to kMaxCloseReasonBytes at a UTF-8
  // boundary) once the message in flight is written, waits for the peer's close frame (up
  // to the handshake timeout) and ends the connection. Only the first call counts.
  virtual void close(std::uint16_t code, std::string reason) = 0;
  // Runs `fn` on the connection's strand; from any thread. After the end `fn` still runs.
  virtual void post(std::function<void()> fn) = 0;
  // Runs `fn` on the strand `delay` from now, unless the connection has ended by then (its
  // end cancels it). One timer: a later call replaces an earlier one not yet run. On the
  // strand only, after start().
  virtual void after(std::chrono::milliseconds delay, std::function<void()> fn) = 0;
  // The peer's address, "127.0.0.1:53412", for log lines.
  virtual const std::string& remote() const = 0;
  // The upgrade request's target, path and query as sent: "/ws?session=abc".
  virtual const std::string& target() const = 0;
};

// Gets each accepted WebSocket (on its strand). It should call start(); a connection that
// is never started is closed when the last reference to it goes.
using WebSocketHandler = std::function<void(std::shared_ptr<WebSocket>)>;
using WebSocketRoutes = std::map<std::string, WebSocketHandler, std::less<>>;

// `reason` cut to at most `max_bytes` bytes without splitting a UTF-8 sequence.
std::string truncate_utf8(std::string reason, std::size_t max_bytes = kMaxCloseReasonBytes);

}  // namespace sculpt::net
