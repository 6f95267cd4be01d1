// Routing through HAProxy (docker/haproxy.cfg, via tests/integration/haproxy_process.h) in
// front of plain replicas, each with its own SQLite store: a session's gRPC calls (hashed by
// x-sculpt-session) and its WebSocket (hashed by /ws?session=) reach the same replica, also
// with one replica down, and the sessions of the replicas that stay up do not move; idle
// streams outlive the proxy's timeouts thanks to the replicas' keepalives (and do not
// without them); a call whose session differs from its routing key is refused.

#include <gtest/gtest.h>

#include <algorithm>
#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <fstream>
#include <functional>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "integration/haproxy_process.h"
#include "integration/support.h"

namespace sculpt::integration {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using std::chrono::seconds;

// The replica id a server announced in its listening line.
std::string replica_id_of(ServerProcess& server) {
  const auto line = server.wait_for_log({{"msg", "listening"}}, milliseconds(1000));
  return line ? parse_logfmt(*line)["replica"] : std::string();
}

// Session ids as the server makes them (16 of [A-Za-z0-9]), from a fixed seed.
std::vector<std::string> random_session_ids(int n) {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789";
  std::mt19937 rng(15);
  std::uniform_int_distribution<int> pick(0, 61);
  std::vector<std::string> ids(static_cast<std::size_t>(n));
  for (std::string& id : ids)
    for (int i = 0; i < 16; ++i) id += kAlphabet[pick(rng)];
  return ids;
}

// A WebSocket client of /ws on a blocking Beast stream; it answers the server's pings
// whenever a read is pending.
class WsClient {
 public:
  // Upgrades GET `target` on 127.0.0.1:`port`; false with *error when the handshake fails.
  bool open(int port, const std::string& target, std::string* error) {
    beast::error_code ec;
    asio::ip::tcp::resolver resolver(ioc_);
    const auto endpoints = resolver.resolve("127.0.0.1", std::to_string(port), ec);
    if (!ec) beast::get_lowest_layer(ws_).connect(endpoints, ec);
    if (ec) {
      *error = "connect: " + ec.message();
      return false;
    }
    beast::get_lowest_layer(ws_).expires_after(seconds(10));
    ws_.handshake(response_, "127.0.0.1:" + std::to_string(port), target, ec);
    beast::get_lowest_layer(ws_).expires_never();
    if (ec) {
      *error = "handshake: " + ec.message();
      return false;
    }
    ws_.binary(true);
    return true;
  }

  // The upgrade response's header `name`.
  std::string header(const std::string& name) const {
    const auto it = response_.find(name);
    return it == response_.end() ? std::string() : std::string(it->value());
  }

  bool send(const v1::ClientMessage& m) {
    beast::error_code ec;
    ws_.write(asio::buffer(m.SerializeAsString()), ec);
    return !ec;
  }

  // Takes messages until `done(message)` is true, the connection ends or `timeout` passes; true
  // when done. *closed gets whether the connection ended, *reason its close reason. Between
  // calls a read stays pending, so the server's pings are answered whenever one runs.
  bool read_until(const std::function<bool(const v1::ServerMessage&)>& done, milliseconds timeout,
                  bool* closed = nullptr, std::string* reason = nullptr) {
    const auto deadline = Clock::now() + timeout;
    bool finished = false;
    for (;;) {
      while (!finished && !messages_.empty()) {
        finished = done(messages_.front());
        messages_.erase(messages_.begin());
      }
      if (finished || ended_ || Clock::now() >= deadline) break;
      if (!reading_) start_read();
      ioc_.restart();
      ioc_.run_one_until(deadline);
    }
    if (closed) *closed = ended_;
    if (reason) *reason = reason_;
    return finished;
  }

 private:
  void start_read() {
    reading_ = true;
    ws_.async_read(buffer_, [this](beast::error_code ec, std::size_t) {
      reading_ = false;
      if (ec) {
        ended_ = true;
        reason_ = std::string(ws_.reason().reason.c_str());
        return;
      }
      v1::ServerMessage m;
      if (m.ParseFromString(beast::buffers_to_string(buffer_.data())))
        messages_.push_back(std::move(m));
      buffer_.consume(buffer_.size());
      start_read();
    });
  }

  asio::io_context ioc_;
  websocket::stream<beast::tcp_stream> ws_{ioc_};
  websocket::response_type response_;
  beast::flat_buffer buffer_;
  std::vector<v1::ServerMessage> messages_;
  bool reading_ = false;
  bool ended_ = false;
  std::string reason_;
};

v1::ClientMessage hello(const std::string& session_id, const std::string& key = {}) {
  v1::ClientMessage m;
  m.mutable_hello()->set_session_id(session_id);
  m.mutable_hello()->set_display_name("router");
  m.mutable_hello()->set_key(key);
  return m;
}

class Routing : public ServerTest {
 protected:
  void SetUp() override {
    if (haproxy_binary().empty()) GTEST_SKIP() << "haproxy is not installed";
  }

  // Starts `n` replicas with these flags; fatal on failure.
  void start_replicas(int n, const std::vector<std::string>& flags) {
    auto args = default_args();
    args.insert(args.end(), flags.begin(), flags.end());
    for (int i = 0; i < n; ++i) {
      ServerProcess* s = start_extra_server(args);
      ASSERT_NE(s, nullptr);
      replicas_.push_back(s);
      ids_.push_back(replica_id_of(*s));
      ASSERT_FALSE(ids_.back().empty()) << "no replica= in the listening line";
    }
    ASSERT_EQ(std::set<std::string>(ids_.begin(), ids_.end()).size(), ids_.size())
        << "replica ids must differ";
  }

  // HAProxy in front of every replica started; fatal on failure.
  void start_proxy(std::optional<milliseconds> stream_timeout = std::nullopt) {
    HaproxyOptions o;
    for (ServerProcess* s : replicas_) o.replicas.push_back({s->grpc_port(), s->http_port()});
    o.stream_timeout = stream_timeout;
    proxy_ = std::make_unique<HaproxyProcess>(o);
    std::string error;
    ASSERT_TRUE(proxy_->start(&error)) << error;
    proxied_ = std::make_unique<client::SessionClient>(
        client::SessionClient::connect(proxy_->grpc_target()));
  }

  // The replica that answered a GetSession through the proxy for `id` (NOT_FOUND: these
  // replicas share no store; the header says who answered all the same).
  std::string grpc_replica(const std::string& id) {
    const auto r = proxied_->get_session(id, milliseconds(5000));
    EXPECT_EQ(r.status.error_code(), grpc::StatusCode::NOT_FOUND)
        << id << ": " << describe(r.status);
    return r.served_by;
  }
  // The replica that answered the WebSocket upgrade of /ws?session=`id` through the proxy.
  std::string ws_replica(const std::string& id) {
    WsClient ws;
    std::string error;
    EXPECT_TRUE(ws.open(proxy_->http_port(), "/ws?session=" + id, &error)) << id << ": " << error;
    return ws.header("x-sculpt-replica");
  }

  void TearDown() override {
    if (HasFailure() && proxy_) {
      std::cerr << "--- haproxy log ---\n"
                << proxy_->log_text() << "--- haproxy config ---\n"
                << proxy_->config();
    }
    proxy_.reset();
    ServerTest::TearDown();
  }

  std::vector<ServerProcess*> replicas_;
  std::vector<std::string> ids_;
  std::unique_ptr<HaproxyProcess> proxy_;
  std::unique_ptr<client::SessionClient> proxied_;
};

TEST(HaproxyConfig, IsGeneratedFromTheDockerFile) {
  std::ifstream in(haproxy_template_path());
  std::ostringstream text;
  text << in.rdbuf();
  HaproxyOptions o;
  o.replicas = {{1001, 2001}, {1002, 2002}};
  o.stream_timeout = milliseconds(3000);
  std::string error;
  const std::string config = haproxy_config(text.str(), o, 5000, 6000, &error);
  ASSERT_FALSE(config.empty()) << error;
  for (const char* line :
       {"bind 127.0.0.1:5000 proto h2", "bind 127.0.0.1:6000", "balance hdr(x-sculpt-session)",
        "balance url_param session",
        "server r1 127.0.0.1:1001 id 1 proto h2 check port 2001 check-proto h1",
        "server r2 127.0.0.1:1002 id 2 proto h2 check port 2002 check-proto h1",
        "server r1 127.0.0.1:2001 id 1 check", "server r2 127.0.0.1:2002 id 2 check",
        "timeout client 3000ms", "timeout server 3000ms", "timeout tunnel 3000ms"})
    EXPECT_NE(config.find(line), std::string::npos) << line << " in\n" << config;
  EXPECT_EQ(config.find("sculpt-3"), std::string::npos) << "one server line per replica";
  EXPECT_EQ(config.find("\n  option redispatch"), std::string::npos);
}

// 30 session ids: GetSession (gRPC, x-sculpt-session) and the /ws upgrade reach the same
// replica, the ids spread over all three; with one replica killed, again 30 of 30, and every
// id whose replica is still up stays where it was (consistent hashing).
TEST_F(Routing, BothProtocolsOfASessionReachTheSameReplicaAlsoWithOneDown) {
  ASSERT_NO_FATAL_FAILURE(start_replicas(3, {}));
  ASSERT_NO_FATAL_FAILURE(start_proxy());
  const std::vector<std::string> sessions = random_session_ids(30);

  std::map<std::string, std::string> home;  // session -> replica
  int same = 0;
  for (const std::string& id : sessions) {
    const std::string over_grpc = grpc_replica(id);
    const std::string over_ws = ws_replica(id);
    EXPECT_FALSE(over_grpc.empty()) << id;
    if (!over_grpc.empty() && over_grpc == over_ws) ++same;
    home[id] = over_grpc;
  }
  EXPECT_EQ(same, 30) << "sessions whose gRPC and WebSocket reached the same replica";
  std::map<std::string, int> per_replica;
  for (const auto& [id, r] : home) ++per_replica[r];
  EXPECT_EQ(per_replica.size(), 3u) << "30 ids over 3 replicas: each should get some";

  // the replica of the first session dies; HAProxy's health check takes it out of the ring
  const std::string dead = home[sessions[0]];
  const auto victim = std::find(ids_.begin(), ids_.end(), dead);
  ASSERT_NE(victim, ids_.end());
  replicas_[static_cast<std::size_t>(victim - ids_.begin())]->kill9();
  const auto deadline = Clock::now() + seconds(20);
  std::string moved_to;
  // note: each backend checks on its own, so both must have moved (the proxy does not retry
  // a request that reached the dead one: docker/haproxy.cfg)
  while (Clock::now() < deadline) {
    const auto r = proxied_->get_session(sessions[0], milliseconds(2000));
    moved_to = r.served_by;
    WsClient ws;
    std::string error;
    const bool ws_moved = ws.open(proxy_->http_port(), "/ws?session=" + sessions[0], &error) &&
                          ws.header("x-sculpt-replica") != dead;
    if (!moved_to.empty() && moved_to != dead && ws_moved) break;
    std::this_thread::sleep_for(milliseconds(100));
  }
  ASSERT_FALSE(moved_to.empty()) << "no live replica answered for the dead one's session";
  ASSERT_NE(moved_to, dead);

  int same_after = 0, stayed = 0, had_live_home = 0;
  for (const std::string& id : sessions) {
    const std::string over_grpc = grpc_replica(id);
    const std::string over_ws = ws_replica(id);
    EXPECT_NE(over_grpc, dead) << id;
    if (!over_grpc.empty() && over_grpc == over_ws) ++same_after;
    if (home[id] != dead) {
      ++had_live_home;
      if (over_grpc == home[id]) ++stayed;
    }
  }
  EXPECT_EQ(same_after, 30) << "with one replica down";
  EXPECT_EQ(stayed, had_live_home) << "sessions of the replicas that stayed up did not move";
}

// Through HAProxy with 3 s client/server/tunnel timeouts, a Join, a Watch and a WebSocket
// sit idle for 8 s and are still open (the replica writes KeepAlive messages and pings every
// second); then each carries a message. The same Watch on a replica without keepalives is cut.
TEST_F(Routing, IdleStreamsOutliveTheProxyTimeoutsThanksToKeepalives) {
  ASSERT_NO_FATAL_FAILURE(start_replicas(1, {"--keepalive-seconds", "1"}));
  ASSERT_NO_FATAL_FAILURE(start_proxy(milliseconds(3000)));
  proxied_->set_operator_token(kOperatorToken);
  const auto created = proxied_->create_session("idle", "icosphere:2");
  ASSERT_TRUE(created.ok()) << describe(created.status);
  const std::string id = created.value.session_id();
  const std::string key = created.value.editor_key();

  Participant join(*proxied_, id, "idle-join");
  ASSERT_TRUE(join.wait_ready());
  v1::WatchRequest wr;
  wr.set_session_id(id);
  auto watch = proxied_->watch(wr, test_stream_options());
  ASSERT_TRUE(watch->next(kWait)) << "the Watch's first message";
  WsClient ws;
  std::string error;
  ASSERT_TRUE(ws.open(proxy_->http_port(), "/ws?session=" + id, &error)) << error;
  ASSERT_TRUE(ws.send(hello(id, key)));
  // Joined, Snapshot, Presence: then nothing until someone sculpts
  ASSERT_TRUE(ws.read_until([](const v1::ServerMessage& m) { return m.has_presence(); }, kWait));

  // idle for more than twice the proxy's timeouts (the WebSocket's wait answers pings)
  bool ws_closed = true;
  EXPECT_FALSE(ws.read_until([](const v1::ServerMessage& m) { return !m.has_keepalive(); },
                             milliseconds(8000), &ws_closed))
      << "the WebSocket got a message nobody sent";
  EXPECT_FALSE(ws_closed) << "the idle WebSocket was cut";
  EXPECT_FALSE(join.stream().ended()) << describe(join.stream().status().value_or(grpc::Status()));
  EXPECT_FALSE(watch->ended()) << describe(watch->status().value_or(grpc::Status()));

  // and they still work: a stroke from the Join reaches the Watch and the WebSocket
  ASSERT_TRUE(send_all(join, stroke(test_brush(), arc_dabs(3, 0.2, 0.0, 0.3))));
  bool delta = false;
  for (int i = 0; i < 100 && !delta; ++i) {
    auto m = watch->next(milliseconds(200));
    delta = m && m->has_delta();
  }
  EXPECT_TRUE(delta) << "the Watch after the idle time";
  EXPECT_TRUE(ws.read_until([](const v1::ServerMessage& m) { return m.has_delta(); }, kWait))
      << "the WebSocket after the idle time";

  // the control: a replica without keepalives behind the same timeouts loses its idle Watch
  proxy_.reset();
  replicas_.clear();
  ids_.clear();
  ASSERT_NO_FATAL_FAILURE(start_replicas(1, {"--keepalive-seconds", "0"}));
  ASSERT_NO_FATAL_FAILURE(start_proxy(milliseconds(3000)));
  proxied_->set_operator_token(kOperatorToken);
  const auto quiet = proxied_->create_session("quiet", "icosphere:2");
  ASSERT_TRUE(quiet.ok()) << describe(quiet.status);
  wr.set_session_id(quiet.value.session_id());
  auto unkept = proxied_->watch(wr, test_stream_options());
  ASSERT_TRUE(unkept->next(kWait));
  EXPECT_TRUE(unkept->wait_ended(milliseconds(10000)))
      << "an idle Watch without keepalives should be cut at the proxy's 3 s";
}

// x-sculpt-session names one session and the Hello (or the request) another: refused with
// INVALID_ARGUMENT naming both, on Join, Watch, GetSession and /ws.
TEST_F(Routing, ACallWhoseSessionDiffersFromItsRoutingKeyIsRefused) {
  ASSERT_NO_FATAL_FAILURE(start_replicas(1, {}));
  ASSERT_NO_FATAL_FAILURE(start_proxy());
  proxied_->set_operator_token(kOperatorToken);
  const auto created = proxied_->create_session("keyed", "icosphere:1");
  ASSERT_TRUE(created.ok()) << describe(created.status);
  const std::string id = created.value.session_id();
  const std::string other = "SomeOtherSession";
  const auto names_both = [&](const std::string& message) {
    return message.find("'" + id + "'") != std::string::npos &&
           message.find("'" + other + "'") != std::string::npos;
  };

  // Join: the metadata says `other` (open_join with that id), the Hello says `id`
  auto join = proxied_->open_join(test_stream_options(), other);
  v1::Hello h;
  h.set_session_id(id);
  h.set_display_name("mismatch");
  join->send_hello(h);
  ASSERT_TRUE(join->wait_ended(kWait));
  EXPECT_EQ(join->status()->error_code(), grpc::StatusCode::INVALID_ARGUMENT)
      << describe(*join->status());
  EXPECT_TRUE(names_both(join->status()->error_message())) << join->status()->error_message();
  EXPECT_FALSE(join->served_by().empty()) << "the refusal says which replica refused";

  // GetSession and Watch with a hand-made mismatch
  {
    grpc::ClientContext context;
    context.AddMetadata("x-sculpt-session", other);
    context.AddMetadata("authorization", std::string("Bearer ") + kOperatorToken);
    v1::GetSessionRequest request;
    request.set_session_id(id);
    v1::SessionInfo info;
    const grpc::Status s = proxied_->stub().GetSession(&context, request, &info);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << describe(s);
    EXPECT_TRUE(names_both(s.error_message())) << s.error_message();
  }
  {
    grpc::ClientContext context;
    context.AddMetadata("x-sculpt-session", other);
    context.AddMetadata("authorization", std::string("Bearer ") + kOperatorToken);
    v1::WatchRequest request;
    request.set_session_id(id);
    auto reader = proxied_->stub().Watch(&context, request);
    v1::ServerMessage m;
    EXPECT_FALSE(reader->Read(&m));
    const grpc::Status s = reader->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << describe(s);
    EXPECT_TRUE(names_both(s.error_message())) << s.error_message();
  }
  // the matching key is served
  EXPECT_TRUE(proxied_->get_session(id).ok());

  // /ws?session=other with a Hello for id: closed with 1008 and the reason
  WsClient ws;
  std::string error;
  ASSERT_TRUE(ws.open(proxy_->http_port(), "/ws?session=" + other, &error)) << error;
  ASSERT_TRUE(ws.send(hello(id, created.value.editor_key())));
  bool closed = false;
  std::string reason;
  EXPECT_FALSE(
      ws.read_until([](const v1::ServerMessage&) { return true; }, kWait, &closed, &reason))
      << "a message instead of the refusal";
  EXPECT_TRUE(closed);
  EXPECT_EQ(reason.rfind("3 INVALID_ARGUMENT", 0), 0u) << reason;
}

// A session-scoped call that gets UNAVAILABLE from a reached target (here HAProxy with no
// replica up: HTTP 503) is retried with backoff within RetryPolicy::max_total and logged; one
// whose target cannot be reached at all fails at once.
TEST_F(Routing, UnavailableFromTheProxyIsRetriedAnUnreachableTargetIsNot) {
  ASSERT_NO_FATAL_FAILURE(start_replicas(1, {}));
  ASSERT_NO_FATAL_FAILURE(start_proxy());
  ASSERT_TRUE(proxied_->get_session("AnySessionId0001").status.error_code() ==
              grpc::StatusCode::NOT_FOUND);
  const int grpc_port = replicas_[0]->grpc_port();
  replicas_[0]->kill9();
  // note: until its health check marks the replica down, HAProxy retries the refused connects
  // for seconds; after, it answers 503 at once
  const auto deadline = Clock::now() + seconds(15);
  while (http_get(proxy_->http_port(), "/healthz").status != 503 && Clock::now() < deadline)
    std::this_thread::sleep_for(milliseconds(100));

  client::RetryPolicy retry;
  retry.max_total = milliseconds(1500);
  std::vector<std::string> logged;
  proxied_->set_retry(retry);
  proxied_->set_log([&logged](const std::string& line) { logged.push_back(line); });
  const auto through_proxy = proxied_->get_session("AnySessionId0001", milliseconds(5000));
  EXPECT_EQ(through_proxy.status.error_code(), grpc::StatusCode::UNAVAILABLE)
      << describe(through_proxy.status);
  // 100 + 200 + 400 + 800 ms of waits fit in 1.5 s: the first attempt and at least three more
  EXPECT_GE(through_proxy.attempts, 4);
  EXPECT_EQ(logged.size(), static_cast<std::size_t>(through_proxy.attempts - 1));
  ASSERT_FALSE(logged.empty());
  EXPECT_NE(logged[0].find("GetSession AnySessionId0001: UNAVAILABLE"), std::string::npos)
      << logged[0];

  auto direct = client::SessionClient::connect("127.0.0.1:" + std::to_string(grpc_port));
  direct.set_retry(retry);
  const auto unreachable = direct.get_session("AnySessionId0001", milliseconds(2000));
  EXPECT_EQ(unreachable.status.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(unreachable.attempts, 1) << "nobody to ask again";
}

}  // namespace
}  // namespace sculpt::integration
