#include "net/websocket.h"

#include <boost/asio/dispatch.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <optional>
#include <utility>

#include "net/websocket_accept.h"
#include "telemetry/log.h"

namespace sculpt::net {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using telemetry::Level;
using telemetry::log;

std::string truncate_utf8(std::string reason, std::size_t max_bytes) {
  if (reason.size() <= max_bytes) return reason;
  std::size_t cut = max_bytes;
  // note: back up over continuation bytes (10xxxxxx) so no sequence is split
  while (cut > 0 && (static_cast<unsigned char>(reason[cut]) & 0xC0) == 0x80) --cut;
  reason.resize(cut);
  return reason;
}

namespace {

// One connection over `Stream` (PlainStream or TlsStream). Every member is touched on the
// strand only (the stream's executor).
template <class Stream>
class Connection final : public WebSocketConnection,
                         public std::enable_shared_from_this<Connection<Stream>> {
 public:
  Connection(Stream stream, http::request<http::string_body> request,
             const WebSocketOptions& options, WebSocketHandler handler)
      : ws_(std::move(stream)),
        timer_(ws_.get_executor()),
        target_(request.target().data(), request.target().size()),
        request_(std::move(request)),
        handler_(std::move(handler)),
        max_message_bytes_(options.max_message_bytes) {
    beast::error_code ec;
    const auto endpoint = beast::get_lowest_layer(ws_).socket().remote_endpoint(ec);
    if (!ec) remote_ = endpoint.address().to_string() + ":" + std::to_string(endpoint.port());
    // note: the tcp_stream's own timer must be off; the websocket stream has its timeouts
    beast::get_lowest_layer(ws_).expires_never();
    websocket::stream_base::timeout timeouts{};
    timeouts.handshake_timeout = options.handshake_timeout;
    timeouts.idle_timeout = options.idle_timeout;
    timeouts.keep_alive_pings = true;  // a ping at half the idle timeout; browsers answer
    ws_.set_option(timeouts);
    ws_.set_option(websocket::stream_base::decorator(
        [headers = options.response_headers](websocket::response_type& res) {
          res.set(http::field::server, "sculpt-server");
          for (const auto& [name, value] : headers) res.set(name, value);
        }));
    // note: no limit in Beast, whose 1009 carries no reason; read_some() enforces ours
    ws_.read_message_max(0);
    // note: chunk deltas are Draco (already compressed): no permessage-deflate
    ws_.write_buffer_bytes(64 * 1024);
  }

  void accept() {
    ws_.async_accept(request_, [self = this->shared_from_this()](beast::error_code ec) {
      self->request_ = {};
      if (ec) {
        log(Level::kDebug, "websocket handshake failed",
            {{"remote", self->remote_}, {"error", ec.message()}});
        self->ended_ = true;
        return;  // the stream closes with the connection
      }
      WebSocketHandler handler = std::move(self->handler_);
      self->handler_ = nullptr;
      if (handler) handler(self);
    });
  }

  void start(Callbacks callbacks) override {
    if (started_ || ended_) return;
    started_ = true;
    callbacks_ = std::move(callbacks);
    read();
  }

  void send(std::string message) override {
    if (ended_ || closing_ || writing_) return;
    writing_ = true;
    out_ = std::move(message);
    ws_.binary(true);
    ws_.async_write(asio::buffer(out_),
                    [self = this->shared_from_this()](beast::error_code ec, std::size_t) {
                      self->on_write(ec);
                    });
  }

  void close(std::uint16_t code, std::string reason) override {
    if (ended_ || closing_) return;
    closing_ = true;
    our_code_ = code;
    our_reason_ = truncate_utf8(std::move(reason));
    if (!writing_) send_close();
  }

  void post(std::function<void()> fn) override { asio::post(ws_.get_executor(), std::move(fn)); }

  void after(std::chrono::milliseconds delay, std::function<void()> fn) override {
    if (ended_) return;
    timer_.expires_after(delay);
    timer_.async_wait([self = this->shared_from_this(), fn = std::move(fn)](beast::error_code ec) {
      if (!ec && !self->ended_) fn();
    });
  }

  const std::string& remote() const override { return remote_; }
  const std::string& target() const override { return target_; }

  void abort() override {
    asio::dispatch(ws_.get_executor(), [self = this->shared_from_this()] {
      beast::error_code ignored;
      beast::get_lowest_layer(self->ws_).socket().close(ignored);
      // note: with no operation pending nothing else would report the end
      if (!self->reading_ && !self->writing_ && !self->close_pending_)
        self->end(kCloseAbnormal, {});
    });
  }

 private:
  // Reads some of the current message: at most one byte past the limit, so a message above
  // it is detected having buffered no more than that.
  void read() {
    reading_ = true;
    const std::size_t room = max_message_bytes_ + 1 - buffer_.size();
    ws_.async_read_some(buffer_, std::min<std::size_t>(room, kReadChunkBytes),
                        [self = this->shared_from_this()](beast::error_code ec, std::size_t) {
                          self->on_read(ec);
                        });
  }

  void on_read(beast::error_code ec) {
    reading_ = false;
    if (!ec && buffer_.size() > max_message_bytes_) {
      buffer_.consume(buffer_.size());
      close(kCloseTooBig,
            "message too big: above " + std::to_string(max_message_bytes_) + " bytes");
      return;
    }
    if (!ec && !ws_.is_message_done()) return read();
    if (ec) {
      if (closing_) {
        end(our_code_, our_reason_);
      } else if (ec == websocket::error::closed) {
        end(ws_.reason().code, std::string(ws_.reason().reason.data(), ws_.reason().reason.size()));
      } else {
        end(kCloseAbnormal, {});
      }
      return;
    }
    std::string message = beast::buffers_to_string(buffer_.data());
    buffer_.consume(buffer_.size());
    const bool binary = ws_.got_binary();
    // read the next message before handling this one: the callback may close()
    read();
    if (!closing_ && !ended_ && callbacks_.on_message)
      callbacks_.on_message(std::move(message), binary);
  }

  void on_write(beast::error_code ec) {
    writing_ = false;
    out_.clear();
    if (ec) {
      beast::error_code ignored;
      beast::get_lowest_layer(ws_).socket().close(ignored);  // the read ends and reports
      if (!reading_ && !close_pending_) end(kCloseAbnormal, {});
      return;
    }
    if (closing_) {
      send_close();
      return;
    }
    if (!ended_ && callbacks_.on_sent) callbacks_.on_sent();
  }

  void send_close() {
    close_pending_ = true;
    ws_.async_close(websocket::close_reason(static_cast<websocket::close_code>(our_code_),
                                            beast::string_view(our_reason_)),
                    [self = this->shared_from_this()](beast::error_code) {
                      self->close_pending_ = false;
                      // note: a pending read ends too (with `closed` or aborted) and may
                      // report first; end() runs once
                      if (!self->reading_) self->end(self->our_code_, self->our_reason_);
                    });
  }

  void end(std::uint16_t code, const std::string& reason) {
    if (ended_) return;
    ended_ = true;
    timer_.cancel();
    Callbacks callbacks = std::move(callbacks_);
    callbacks_ = {};
    if (callbacks.on_closed) callbacks.on_closed(code, reason);
  }

  static constexpr std::size_t kReadChunkBytes = 64 * 1024;

  websocket::stream<Stream> ws_;
  asio::steady_timer timer_;  // after()
  const std::string target_;
  http::request<http::string_body> request_;  // until the handshake is done
  WebSocketHandler handler_;
  const std::size_t max_message_bytes_;
  std::string remote_ = "?";
  Callbacks callbacks_;
  beast::flat_buffer buffer_;
  std::string out_;  // the message being written
  bool started_ = false;
  bool reading_ = false;
  bool writing_ = false;
  bool closing_ = false;        // close() was called
  bool close_pending_ = false;  // async_close in flight
  bool ended_ = false;          // on_closed has run (or the handshake failed)
  std::uint16_t our_code_ = kCloseNormal;
  std::string our_reason_;
};

template <class Stream>
std::shared_ptr<WebSocketConnection> accept(Stream stream, http::request<http::string_body> request,
                                            const WebSocketOptions& options,
                                            WebSocketHandler handler) {
  auto connection = std::make_shared<Connection<Stream>>(std::move(stream), std::move(request),
                                                         options, std::move(handler));
  connection->accept();
  return connection;
}

}  // namespace

std::shared_ptr<WebSocketConnection> accept_websocket(PlainStream stream,
                                                      http::request<http::string_body> request,
                                                      const WebSocketOptions& options,
                                                      WebSocketHandler handler) {
  return accept(std::move(stream), std::move(request), options, std::move(handler));
}

std::shared_ptr<WebSocketConnection> accept_websocket(TlsStream stream,
                                                      http::request<http::string_body> request,
                                                      const WebSocketOptions& options,
                                                      WebSocketHandler handler) {
  return accept(std::move(stream), std::move(request), options, std::move(handler));
}

void abort_websocket(const std::shared_ptr<WebSocketConnection>& connection) {
  if (connection) connection->abort();
}

}  // namespace sculpt::net
