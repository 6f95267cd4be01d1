#include "integration/ws_participant.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

namespace sculpt::integration {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;

struct WsParticipant::Socket {
  asio::io_context io;
  websocket::stream<asio::ip::tcp::socket> ws{io};
  std::mutex write_mutex;
};

WsParticipant::WsParticipant(int http_port, const std::string& session_id,
                             const std::string& display_name, std::uint64_t resume_after_seq,
                             client::Replica replica, const std::string& key,
                             std::uint32_t keepalive_ms)
    : socket_(std::make_unique<Socket>()), replica_(std::move(replica)) {
  beast::error_code ec;
  asio::ip::tcp::endpoint endpoint(asio::ip::make_address("127.0.0.1"),
                                   static_cast<unsigned short>(http_port));
  socket_->ws.next_layer().connect(endpoint, ec);
  if (!ec) {
    const std::string host = "127.0.0.1:" + std::to_string(http_port);
    socket_->ws.set_option(websocket::stream_base::decorator([host](websocket::request_type& req) {
      req.set(beast::http::field::origin, "http://" + host);
    }));
    socket_->ws.handshake(host, "/ws?session=" + session_id, ec);
  }
  if (ec) {
    error_ = "websocket upgrade: " + ec.message();
    closed_ = true;
    return;
  }
  socket_->ws.binary(true);
  v1::ClientMessage hello;
  hello.mutable_hello()->set_session_id(session_id);
  hello.mutable_hello()->set_display_name(display_name);
  hello.mutable_hello()->set_resume_after_seq(resume_after_seq);
  if (!key.empty()) hello.mutable_hello()->set_key(key);
  hello.mutable_hello()->set_keepalive_ms(keepalive_ms);
  socket_->ws.write(asio::buffer(hello.SerializeAsString()), ec);
  if (ec) {
    error_ = "websocket hello: " + ec.message();
    closed_ = true;
    return;
  }
  connected_ = true;
  reader_ = std::thread([this] { read_loop(); });
}

WsParticipant::~WsParticipant() {
  if (socket_) {
    beast::error_code ec;
    socket_->ws.next_layer().shutdown(asio::ip::tcp::socket::shutdown_both, ec);
    socket_->ws.next_layer().close(ec);
  }
  if (reader_.joinable()) reader_.join();
}

void WsParticipant::read_loop() {
  for (;;) {
    beast::flat_buffer buffer;
    beast::error_code ec;
    socket_->ws.read(buffer, ec);
    std::lock_guard lock(mutex_);
    if (ec) {
      closed_ = true;
      if (ec == websocket::error::closed) {
        close_code_ = socket_->ws.reason().code;
        close_reason_ =
            std::string(socket_->ws.reason().reason.data(), socket_->ws.reason().reason.size());
      } else {
        error_ = ec.message();
      }
      arrived_.notify_all();
      return;
    }
    queue_.push_back(beast::buffers_to_string(buffer.data()));
    arrived_.notify_all();
  }
}

bool WsParticipant::send(v1::StrokeEvent event, std::uint64_t client_seq) {
  if (event.has_dab()) event.mutable_dab()->set_client_seq(client_seq);
  v1::ClientMessage m;
  *m.mutable_event() = std::move(event);
  m.set_client_seq(client_seq);
  return send_message(m);
}

bool WsParticipant::send_message(const v1::ClientMessage& m) {
  std::lock_guard lock(socket_->write_mutex);
  if (closed()) return false;
  beast::error_code ec;
  socket_->ws.write(asio::buffer(m.SerializeAsString()), ec);
  return !ec;
}

void WsParticipant::drain() {
  std::deque<std::string> batch;
  {
    std::lock_guard lock(mutex_);
    batch.swap(queue_);
  }
  for (const std::string& bytes : batch) {
    v1::ServerMessage m;
    if (!m.ParseFromString(bytes)) continue;
    std::string error;
    switch (m.message_case()) {
      case v1::ServerMessage::kJoined:
        joined = m.joined();
        break;
      case v1::ServerMessage::kSnapshot:
      case v1::ServerMessage::kDelta:
        replica_.apply(m, &error);
        break;
      case v1::ServerMessage::kAck:
        acks[m.ack().client_seq()] = m.ack().seq();
        max_ack_seq = std::max(max_ack_seq, m.ack().seq());
        break;
      case v1::ServerMessage::kError:
        errors[m.error().client_seq()] = m.error();
        break;
      case v1::ServerMessage::kPresence:
        presence = m.presence();
        break;
      case v1::ServerMessage::kKeepalive:
        ++keepalives;
        break;
      default:
        break;
    }
  }
}

bool WsParticipant::has_queued() const {
  std::lock_guard lock(mutex_);
  return !queue_.empty();
}

void WsParticipant::wait_some(std::chrono::milliseconds d) {
  std::unique_lock lock(mutex_);
  arrived_.wait_for(lock, d, [this] { return !queue_.empty() || closed_; });
}

bool WsParticipant::closed() const {
  std::lock_guard lock(mutex_);
  return closed_;
}
int WsParticipant::close_code() const {
  std::lock_guard lock(mutex_);
  return close_code_;
}
std::string WsParticipant::close_reason() const {
  std::lock_guard lock(mutex_);
  return close_reason_;
}
std::string WsParticipant::error() const {
  std::lock_guard lock(mutex_);
  return error_;
}

}  // namespace sculpt::integration
