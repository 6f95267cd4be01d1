#pragma once
// A browser-like participant for the integration tests: the page's Join over a WebSocket
// (`GET /ws?session=ID`, binary frames of serialized ClientMessage / ServerMessage,
// net/websocket_join.h), with a reader thread, a replica of the mesh and its acks. Every wait
// is bounded; the destructor closes the socket and joins the reader.

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "lib/replica.h"
#include "sculpt/v1/sculpt.pb.h"

namespace sculpt::integration {

class WsParticipant {
 public:
  // Connects to 127.0.0.1:`http_port`, upgrades `/ws?session=ID` and sends the Hello
  // (`resume_after_seq`, `key` when not empty, `keepalive_ms`). connected() says whether the
  // upgrade worked (error() why not).
  WsParticipant(int http_port, const std::string& session_id, const std::string& display_name,
                std::uint64_t resume_after_seq = 0, client::Replica replica = {},
                const std::string& key = "", std::uint32_t keepalive_ms = 0);
  ~WsParticipant();
  WsParticipant(const WsParticipant&) = delete;
  WsParticipant& operator=(const WsParticipant&) = delete;

  bool connected() const { return connected_; }
  std::string error() const;
  // Sends one event with client number `client_seq` (a dab also as Dab.client_seq); false
  // when the socket is closed.
  bool send(v1::StrokeEvent event, std::uint64_t client_seq);
  // Sends any ClientMessage as it is (a cursor, a rename); false when the socket is closed.
  bool send_message(const v1::ClientMessage& message);
  // Applies what arrived until `done()` or `timeout`; true when done() became true.
  template <class F>
  bool pump_until(F done, std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      drain();
      if (done()) return true;
      if (std::chrono::steady_clock::now() >= end || (closed() && !has_queued())) return done();
      wait_some(std::chrono::milliseconds(20));
    }
  }
  // The socket ended: a close frame (close_code(), close_reason()) or a broken connection.
  bool closed() const;
  int close_code() const;
  std::string close_reason() const;

  client::Replica& replica() { return replica_; }
  std::map<std::uint64_t, std::uint64_t> acks;     // client_seq -> seq
  std::map<std::uint64_t, v1::EventError> errors;  // client_seq -> error
  std::optional<v1::Joined> joined;
  std::optional<v1::Presence> presence;  // the newest
  int keepalives = 0;                    // KeepAlive messages received
  std::uint64_t max_ack_seq = 0;

 private:
  struct Socket;
  void read_loop();
  void drain();  // applies the queued messages (the caller's thread)
  bool has_queued() const;
  void wait_some(std::chrono::milliseconds d);

  std::unique_ptr<Socket> socket_;
  client::Replica replica_;
  bool connected_ = false;
  mutable std::mutex mutex_;
  std::condition_variable arrived_;
  std::deque<std::string> queue_;  // ServerMessage bytes
  bool closed_ = false;
  int close_code_ = 0;
  std::string close_reason_, error_;
  std::thread reader_;
};

}  // namespace sculpt::integration
