// The browser client's transport, through a real SculptServer on 127.0.0.1 (ports 0, a temp
// data dir and web dir), with Beast's WebSocket and HTTP clients on real sockets: the
// handshake, Hello -> Joined + Snapshot + Presence, an event -> Ack and a Delta echoing the
// dab, every error before a Hello as a close frame with its code and reason, the key in the
// Hello (none: 16, a viewer key: read-only), the size limit (1009), shutdown (1013), the JSON
// session API (the operator's list) and the static page routes.

#include "net/websocket.h"

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <thread>

#include "net/http_server.h"
#include "net/server.h"
#include "net/websocket_join.h"
#include "sculpt/v1/sculpt.pb.h"
#include "support/temp_dir.h"
#include "telemetry/log.h"

namespace sculpt::net {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace fs = std::filesystem;
using tcp = asio::ip::tcp;
using namespace std::chrono_literals;
using test::TempDir;

void write_file(const fs::path& p, const std::string& bytes) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << bytes;
}

struct HttpAnswer {
  int status = 0;
  std::string body;
  std::string content_type;
  std::string cache_control;
  std::string etag;
};

// One HTTP/1.1 request on a fresh connection, every step bounded by 5 s. `target` goes on
// the wire exactly as given (no normalization): "/../x" reaches the server as "/../x".
HttpAnswer http_request(std::uint16_t port, http::verb method, const std::string& target,
                        const std::string& body = {},
                        const std::string& content_type = "application/json",
                        const std::string& authorization = {}) {
  asio::io_context ioc;
  beast::tcp_stream stream(ioc);
  stream.expires_after(5s);
  HttpAnswer answer;
  stream.async_connect(
      tcp::endpoint(asio::ip::make_address("127.0.0.1"), port), [&](beast::error_code ec) {
        if (ec) return;
        auto req = std::make_shared<http::request<http::string_body>>(method, target, 11);
        req->set(http::field::host, "127.0.0.1");
        if (!authorization.empty()) req->set(http::field::authorization, authorization);
        if (!body.empty()) {
          req->set(http::field::content_type, content_type);
          req->body() = body;
        }
        req->prepare_payload();
        http::async_write(stream, *req, [&, req](beast::error_code wec, std::size_t) {
          if (wec) return;
          auto buffer = std::make_shared<beast::flat_buffer>();
          auto res = std::make_shared<http::response<http::string_body>>();
          http::async_read(stream, *buffer, *res,
                           [&, buffer, res](beast::error_code rec, std::size_t) {
                             if (rec) return;
                             answer.status = static_cast<int>(res->result_int());
                             answer.body = res->body();
                             answer.content_type = std::string((*res)[http::field::content_type]);
                             answer.cache_control = std::string((*res)[http::field::cache_control]);
                             answer.etag = std::string((*res)[http::field::etag]);
                           });
        });
      });
  ioc.run_for(6s);
  return answer;
}

// A Beast WebSocket client; every operation runs the io_context for at most 5 s.
class WsClient {
 public:
  // Connects and upgrades at `path`, sending `origin` as the Origin header when not empty;
  // false (and *status the HTTP answer) when refused.
  bool connect(std::uint16_t port, const std::string& path = "/ws", int* status = nullptr,
               const std::string& origin = {}) {
    if (!origin.empty())
      ws_.set_option(websocket::stream_base::decorator(
          [origin](websocket::request_type& req) { req.set(http::field::origin, origin); }));
    beast::error_code result = asio::error::timed_out;
    beast::get_lowest_layer(ws_).expires_after(5s);
    beast::get_lowest_layer(ws_).async_connect(
        tcp::endpoint(asio::ip::make_address("127.0.0.1"), port), [&](beast::error_code ec) {
          if (ec) {
            result = ec;
            return;
          }
          beast::get_lowest_layer(ws_).expires_never();
          ws_.async_handshake(response_, "127.0.0.1", path,
                              [&](beast::error_code hec) { result = hec; });
        });
    run();
    if (status) *status = static_cast<int>(response_.result_int());
    return !result;
  }

  int handshake_status() const { return static_cast<int>(response_.result_int()); }

  void send(const std::string& bytes, bool binary = true) {
    ws_.binary(binary);
    beast::error_code result = asio::error::timed_out;
    ws_.async_write(asio::buffer(bytes), [&](beast::error_code ec, std::size_t) { result = ec; });
    run();
    ASSERT_FALSE(result) << result.message();
  }

  void send(const v1::ClientMessage& m) { send(m.SerializeAsString()); }

  // The next message, or nullopt with *error set (websocket::error::closed after a close
  // frame: see close_code()/close_reason()).
  std::optional<v1::ServerMessage> read(beast::error_code* error = nullptr) {
    beast::flat_buffer buffer;
    beast::error_code result = asio::error::timed_out;
    ws_.async_read(buffer, [&](beast::error_code ec, std::size_t) { result = ec; });
    run();
    if (error) *error = result;
    if (result) return std::nullopt;
    EXPECT_TRUE(ws_.got_binary());
    v1::ServerMessage m;
    EXPECT_TRUE(m.ParseFromString(beast::buffers_to_string(buffer.data())));
    return m;
  }

  // Reads until a message of `kind` arrives (at most 50 messages).
  std::optional<v1::ServerMessage> read_until(v1::ServerMessage::MessageCase kind) {
    for (int i = 0; i < 50; ++i) {
      auto m = read();
      if (!m) return std::nullopt;
      if (m->message_case() == kind) return m;
    }
    return std::nullopt;
  }

  // Reads until the server closes; true when it sent a close frame.
  bool read_close() {
    for (int i = 0; i < 50; ++i) {
      beast::error_code ec;
      if (!read(&ec)) return ec == websocket::error::closed;
    }
    return false;
  }

  // Waits up to `bound` for the server's close frame, reading nothing else.
  bool wait_close(std::chrono::milliseconds bound) {
    beast::flat_buffer buffer;
    beast::error_code result = asio::error::timed_out;
    ws_.async_read(buffer, [&](beast::error_code ec, std::size_t) { result = ec; });
    ioc_.restart();
    ioc_.run_for(bound);
    return result == websocket::error::closed;
  }

  int close_code() const { return ws_.reason().code; }
  std::string close_reason() const { return std::string(ws_.reason().reason.c_str()); }

 private:
  void run() {
    ioc_.restart();
    ioc_.run_for(5s);
  }

  asio::io_context ioc_;
  websocket::stream<beast::tcp_stream> ws_{ioc_};
  websocket::response_type response_;
};

v1::ClientMessage begin(std::uint64_t client_seq) {
  v1::ClientMessage m;
  m.set_client_seq(client_seq);
  v1::BrushSettings* b = m.mutable_event()->mutable_begin()->mutable_brush();
  b->set_tool(v1::BRUSH_TOOL_DRAW);
  b->set_radius(0.2f);
  b->set_strength(0.5f);
  b->set_detail_mode(v1::DETAIL_MODE_CONSTANT);
  b->set_detail_size(0.03f);
  return m;
}

v1::ClientMessage dab(std::uint64_t client_seq) {
  v1::ClientMessage m;
  m.set_client_seq(client_seq);
  v1::Dab* d = m.mutable_event()->mutable_dab();
  d->mutable_point()->mutable_position()->set_z(1.0f);
  d->mutable_point()->mutable_normal()->set_z(1.0f);
  d->set_client_seq(client_seq);
  return m;
}

class WebSocketServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    telemetry::set_min_level(telemetry::Level::kWarn);
    write_file(web_.path() / "index.html", "<!doctype html><title>t</title>");
    ServeOptions o;
    o.bind_address = "127.0.0.1";
    o.grpc_port = 0;
    o.http_port = 0;
    o.web_dir = web_.str();
    o.registry.store = (data_.path() / "data").string();
    o.registry.threads = 2;
    o.registry.max_sessions = 4;
    o.access.operator_token = kToken;
    std::string error;
    server_ = SculptServer::start(o, &error);
    ASSERT_NE(server_, nullptr) << error;
    port_ = server_->http_port();
  }

  void TearDown() override {
    if (server_) server_->shutdown();
  }

  // Creates a session through the JSON API; its keys go to editor_keys_ and viewer_keys_.
  std::string create_session(const std::string& primitive = "icosphere:2") {
    const HttpAnswer a =
        http_request(port_, http::verb::post, "/api/sessions",
                     R"({"name":"t","base":{"primitive":")" + primitive + R"("}})");
    EXPECT_EQ(a.status, 201) << a.body;
    v1::SessionInfo info;
    EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(a.body, &info).ok()) << a.body;
    EXPECT_FALSE(info.editor_key().empty()) << a.body;
    editor_keys_[info.session_id()] = info.editor_key();
    viewer_keys_[info.session_id()] = info.viewer_key();
    return info.session_id();
  }

  // A Hello with the session's editor key (none for an id this test did not create), or
  // `key` when given.
  v1::ClientMessage hello(const std::string& session_id, const std::string& name = "tester",
                          std::uint64_t resume_after_seq = 0,
                          const std::optional<std::string>& key = std::nullopt) const {
    v1::ClientMessage m;
    m.mutable_hello()->set_session_id(session_id);
    m.mutable_hello()->set_display_name(name);
    m.mutable_hello()->set_resume_after_seq(resume_after_seq);
    const auto known = editor_keys_.find(session_id);
    if (key)
      m.mutable_hello()->set_key(*key);
    else if (known != editor_keys_.end())
      m.mutable_hello()->set_key(known->second);
    return m;
  }

  static constexpr const char* kToken = "unit-operator-token";
  std::map<std::string, std::string> editor_keys_, viewer_keys_;

  TempDir data_;
  TempDir web_;
  std::unique_ptr<SculptServer> server_;
  std::uint16_t port_ = 0;
};

TEST_F(WebSocketServerTest, HandshakeThenHelloGetsJoinedSnapshotAndPresence) {
  const std::string id = create_session();
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  EXPECT_EQ(c.handshake_status(), 101);
  c.send(hello(id, "alice"));
  auto joined = c.read();
  ASSERT_TRUE(joined);
  ASSERT_TRUE(joined->has_joined());
  EXPECT_EQ(joined->joined().participant_id(), 1u);
  EXPECT_EQ(joined->joined().session().session_id(), id);
  auto snapshot = c.read();
  ASSERT_TRUE(snapshot);
  ASSERT_TRUE(snapshot->has_snapshot());
  EXPECT_EQ(snapshot->snapshot().seq(), 0u);
  EXPECT_GT(snapshot->snapshot().chunks_size(), 0);
  EXPECT_GT(snapshot->snapshot().grid().range(), 0.0f);
  auto presence = c.read_until(v1::ServerMessage::kPresence);
  ASSERT_TRUE(presence);
  ASSERT_EQ(presence->presence().participants_size(), 1);
  EXPECT_EQ(presence->presence().participants(0).display_name(), "alice");
}

TEST_F(WebSocketServerTest, EventsGetAcksAndTheDeltaEchoesTheDab) {
  const std::string id = create_session();
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send(hello(id));
  ASSERT_TRUE(c.read_until(v1::ServerMessage::kSnapshot));
  c.send(begin(1));
  auto ack = c.read_until(v1::ServerMessage::kAck);
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->ack().seq(), 1u);
  EXPECT_EQ(ack->ack().client_seq(), 1u);
  c.send(dab(2));
  // the dab's Delta (with its number) and Ack, in either order within the tick
  bool saw_ack = false, saw_delta = false;
  for (int i = 0; i < 20 && !(saw_ack && saw_delta); ++i) {
    auto m = c.read();
    ASSERT_TRUE(m);
    if (m->has_ack() && m->ack().client_seq() == 2) {
      EXPECT_EQ(m->ack().seq(), 2u);
      saw_ack = true;
    }
    if (m->has_delta() && m->delta().seq() == 2) {
      ASSERT_EQ(m->delta().dabs_size(), 1);
      EXPECT_EQ(m->delta().dabs(0), 2u);
      EXPECT_GT(m->delta().updates_size(), 0);
      saw_delta = true;
    }
  }
  EXPECT_TRUE(saw_ack);
  EXPECT_TRUE(saw_delta);
}

TEST_F(WebSocketServerTest, ABrowserAndASecondBrowserSeeEachOther) {
  const std::string id = create_session();
  WsClient a, b;
  ASSERT_TRUE(a.connect(port_));
  a.send(hello(id, "a"));
  ASSERT_TRUE(a.read_until(v1::ServerMessage::kSnapshot));
  ASSERT_TRUE(b.connect(port_));
  b.send(hello(id, "b"));
  ASSERT_TRUE(b.read_until(v1::ServerMessage::kSnapshot));
  // a's stroke reaches b as a Delta
  a.send(begin(1));
  a.send(dab(2));
  bool b_saw_delta = false;
  for (int i = 0; i < 30 && !b_saw_delta; ++i) {
    auto m = b.read();
    ASSERT_TRUE(m);
    b_saw_delta = m->has_delta() && m->delta().seq() >= 2 && m->delta().updates_size() > 0 &&
                  m->delta().dabs_size() == 0;  // not b's dabs
  }
  EXPECT_TRUE(b_saw_delta);
}

TEST_F(WebSocketServerTest, ResumeAfterSeqGetsADeltaInsteadOfASnapshot) {
  const std::string id = create_session();
  {
    WsClient c;
    ASSERT_TRUE(c.connect(port_));
    c.send(hello(id));
    ASSERT_TRUE(c.read_until(v1::ServerMessage::kSnapshot));
    c.send(begin(1));
    ASSERT_TRUE(c.read_until(v1::ServerMessage::kAck));
  }
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send(hello(id, "again", 1));
  auto joined = c.read();
  ASSERT_TRUE(joined && joined->has_joined());
  auto next = c.read();
  ASSERT_TRUE(next);
  EXPECT_TRUE(next->has_delta()) << next->DebugString().substr(0, 200);
}

TEST_F(WebSocketServerTest, AFirstMessageThatIsNotAHelloClosesWith1008) {
  const std::string id = create_session();
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send(begin(1));
  ASSERT_TRUE(c.read_close());
  EXPECT_EQ(c.close_code(), 1008);
  EXPECT_EQ(c.close_reason(),
            "3 INVALID_ARGUMENT: the first message of a Join stream must be a Hello");
}

TEST_F(WebSocketServerTest, BytesThatAreNotAClientMessageCloseWith1008) {
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send(std::string("\xff\xff\xff\xff garbage", 12));
  ASSERT_TRUE(c.read_close());
  EXPECT_EQ(c.close_code(), 1008);
  EXPECT_EQ(c.close_reason().rfind("3 INVALID_ARGUMENT:", 0), 0u) << c.close_reason();
}

TEST_F(WebSocketServerTest, ATextMessageClosesWith1003) {
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send("{\"hello\":{}}", /*binary=*/false);
  ASSERT_TRUE(c.read_close());
  EXPECT_EQ(c.close_code(), 1003);
}

TEST_F(WebSocketServerTest, AnUnknownSessionClosesWithNotFound) {
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send(hello("no-such-session"));
  ASSERT_TRUE(c.read_close());
  EXPECT_EQ(c.close_code(), 1008);
  EXPECT_EQ(c.close_reason(), "5 NOT_FOUND: no session 'no-such-session'");
}

TEST_F(WebSocketServerTest, ABadDisplayNameClosesWith1008) {
  const std::string id = create_session();
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send(hello(id, std::string(65, 'x')));
  ASSERT_TRUE(c.read_close());
  EXPECT_EQ(c.close_code(), 1008);
  EXPECT_EQ(c.close_reason(), "3 INVALID_ARGUMENT: display name must be 1..64 bytes, got 65");
}

TEST_F(WebSocketServerTest, AMessageAboveTheLimitClosesWith1009) {
  const std::string id = create_session();
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send(hello(id));
  ASSERT_TRUE(c.read_until(v1::ServerMessage::kSnapshot));
  c.send(std::string((std::size_t{1} << 20) + 1, 'x'));
  ASSERT_TRUE(c.read_close());
  EXPECT_EQ(c.close_code(), 1009);
  // every close frame says why
  EXPECT_EQ(c.close_reason(), "message too big: above 1048576 bytes");
}

TEST_F(WebSocketServerTest, AMessageAtTheLimitIsRead) {
  const std::string id = create_session();
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send(hello(id));
  ASSERT_TRUE(c.read_until(v1::ServerMessage::kSnapshot));
  // exactly the limit: read whole and parsed ("xx" is field 15 = 120, an unknown field, so
  // it is a ClientMessage with nothing in it), refused as an event, and the stream goes on
  c.send(std::string(std::size_t{1} << 20, 'x'));
  const auto error = c.read_until(v1::ServerMessage::kError);
  ASSERT_TRUE(error);
  EXPECT_EQ(error->error().message(), "empty client message");
}

TEST_F(WebSocketServerTest, ForeignOriginsGet403BeforeTheUpgrade) {
  // note: WsClient sends "Host: 127.0.0.1" (no port), so that is the server's own origin
  const std::string own = "http://127.0.0.1";
  const std::vector<std::string> foreign = {"http://evil.example", "null", "https://127.0.0.1",
                                            "http://127.0.0.1:" + std::to_string(port_)};
  for (const std::string& origin : foreign) {
    SCOPED_TRACE(origin);
    WsClient c;
    int status = 0;
    EXPECT_FALSE(c.connect(port_, "/ws", &status, origin));
    EXPECT_EQ(status, 403);
  }
  WsClient same;
  EXPECT_TRUE(same.connect(port_, "/ws", nullptr, own)) << "the page's own origin";
  WsClient upper;
  EXPECT_TRUE(upper.connect(port_, "/ws", nullptr, "HTTP://127.0.0.1"));
}

TEST_F(WebSocketServerTest, NoHelloWithinTenSecondsClosesWith1008AndAReason) {
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(c.wait_close(kHelloTimeout + 5s));
  const auto waited = std::chrono::steady_clock::now() - t0;
  EXPECT_GE(waited, kHelloTimeout - 1s);
  EXPECT_EQ(c.close_code(), 1008);
  EXPECT_EQ(c.close_reason(), "3 INVALID_ARGUMENT: no Hello within 10 s of the upgrade");
}

TEST(AllowedOrigins, SameOriginByDefaultAndTheListBesides) {
  const std::vector<std::string> none;
  EXPECT_TRUE(is_allowed_origin("http://127.0.0.1:8080", "127.0.0.1:8080", false, none));
  EXPECT_TRUE(is_allowed_origin("https://Sculpt.Example", "sculpt.example", true, none));
  EXPECT_FALSE(is_allowed_origin("http://sculpt.example", "sculpt.example", true, none))
      << "a plaintext page of the same host is another origin";
  EXPECT_FALSE(is_allowed_origin("null", "null", false, none));
  EXPECT_FALSE(is_allowed_origin("http://evil.example", "127.0.0.1:8080", false, none));
  EXPECT_FALSE(is_allowed_origin("http://127.0.0.1:8080", "", false, none)) << "no Host";
  const std::vector<std::string> list{"https://app.example"};
  EXPECT_TRUE(is_allowed_origin("https://APP.example", "127.0.0.1:8080", false, list));
  EXPECT_FALSE(is_allowed_origin("https://app.example.evil", "127.0.0.1:8080", false, list));
}

TEST_F(WebSocketServerTest, ShutdownClosesWith1013AndTheStatus) {
  const std::string id = create_session();
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send(hello(id));
  ASSERT_TRUE(c.read_until(v1::ServerMessage::kSnapshot));
  std::thread stopper([&] { server_->shutdown(); });
  const bool closed = c.read_close();
  stopper.join();
  ASSERT_TRUE(closed);
  EXPECT_EQ(c.close_code(), 1013);
  EXPECT_EQ(c.close_reason(), "14 UNAVAILABLE: server shutting down");
}

TEST_F(WebSocketServerTest, AnUpgradeAtAnotherPathGets404) {
  WsClient c;
  int status = 0;
  EXPECT_FALSE(c.connect(port_, "/not-ws", &status));
  EXPECT_EQ(status, 404);
}

TEST_F(WebSocketServerTest, AHelloWithoutTheKeyClosesWithUnauthenticated) {
  const std::string id = create_session();
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send(hello(id, "tester", 0, std::string()));
  ASSERT_TRUE(c.read_close());
  EXPECT_EQ(c.close_code(), 1008);
  EXPECT_EQ(c.close_reason().rfind("16 UNAUTHENTICATED: session '" + id + "' needs its editor", 0),
            0u)
      << c.close_reason();
  WsClient wrong;
  ASSERT_TRUE(wrong.connect(port_));
  wrong.send(hello(id, "tester", 0, std::string("not-the-key")));
  ASSERT_TRUE(wrong.read_close());
  EXPECT_EQ(wrong.close_reason().rfind("7 PERMISSION_DENIED: the key does not open", 0), 0u)
      << wrong.close_reason();
}

// The viewer key joins read-only: the snapshot comes (participant id 0, no presence entry),
// every event is refused with PERMISSION_DENIED and changes nothing.
TEST_F(WebSocketServerTest, TheViewerKeyJoinsReadOnly) {
  const std::string id = create_session();
  WsClient c;
  ASSERT_TRUE(c.connect(port_));
  c.send(hello(id, "watcher", 0, viewer_keys_.at(id)));
  auto joined = c.read();
  ASSERT_TRUE(joined && joined->has_joined());
  EXPECT_EQ(joined->joined().participant_id(), 0u);
  ASSERT_TRUE(c.read_until(v1::ServerMessage::kSnapshot));
  c.send(begin(7));
  auto error = c.read_until(v1::ServerMessage::kError);
  ASSERT_TRUE(error);
  EXPECT_EQ(error->error().code(), 7);  // PERMISSION_DENIED
  EXPECT_EQ(error->error().client_seq(), 7u);
  EXPECT_NE(error->error().message().find("viewer key"), std::string::npos)
      << error->error().message();
}

TEST_F(WebSocketServerTest, SessionApiListsForTheOperatorOnly) {
  HttpAnswer anonymous = http_request(port_, http::verb::get, "/api/sessions");
  EXPECT_EQ(anonymous.status, 401);
  EXPECT_EQ(anonymous.content_type, "application/json");
  EXPECT_NE(anonymous.body.find("\"status\":\"UNAUTHENTICATED\""), std::string::npos)
      << anonymous.body;
  HttpAnswer wrong = http_request(port_, http::verb::get, "/api/sessions", {}, "application/json",
                                  "Bearer not-the-token");
  EXPECT_EQ(wrong.status, 403) << wrong.body;
  const std::string bearer = std::string("Bearer ") + kToken;
  HttpAnswer empty =
      http_request(port_, http::verb::get, "/api/sessions", {}, "application/json", bearer);
  EXPECT_EQ(empty.status, 200);
  EXPECT_EQ(empty.content_type, "application/json");
  EXPECT_EQ(empty.body, "{\"sessions\":[]}\n");
  const std::string id = create_session("cube");
  HttpAnswer list =
      http_request(port_, http::verb::get, "/api/sessions", {}, "application/json", bearer);
  v1::ListSessionsResponse sessions;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(list.body, &sessions).ok()) << list.body;
  ASSERT_EQ(sessions.sessions_size(), 1);
  EXPECT_EQ(sessions.sessions(0).session_id(), id);
  EXPECT_EQ(sessions.sessions(0).faces(), 12u);
  EXPECT_NE(list.body.find("\"session_id\""), std::string::npos);  // the .proto field names
  EXPECT_EQ(sessions.sessions(0).editor_key(), "") << "keys are shown at creation only";
}

TEST_F(WebSocketServerTest, SessionApiErrorsAreJsonWithTheirHttpStatus) {
  HttpAnswer bad = http_request(port_, http::verb::post, "/api/sessions",
                                R"({"name":"t","base":{"primitive":"dodecahedron"}})");
  EXPECT_EQ(bad.status, 400);
  EXPECT_EQ(bad.body.rfind("{\"code\":3,\"status\":\"INVALID_ARGUMENT\",\"message\":\"", 0), 0u)
      << bad.body;
  HttpAnswer not_json = http_request(port_, http::verb::post, "/api/sessions", "name=t");
  EXPECT_EQ(not_json.status, 400);
  HttpAnswer unknown_field =
      http_request(port_, http::verb::post, "/api/sessions", R"({"nom":"t"})");
  EXPECT_EQ(unknown_field.status, 400);
  HttpAnswer form = http_request(port_, http::verb::post, "/api/sessions",
                                 R"({"name":"t","base":{"primitive":"cube"}})", "text/plain");
  EXPECT_EQ(form.status, 415);                         // a cross-site form cannot create sessions
  for (int i = 0; i < 4; ++i) create_session("cube");  // max_sessions is 4
  HttpAnswer full = http_request(port_, http::verb::post, "/api/sessions",
                                 R"({"name":"t","base":{"primitive":"cube"}})");
  EXPECT_EQ(full.status, 429);
  EXPECT_NE(full.body.find("RESOURCE_EXHAUSTED"), std::string::npos);
  HttpAnswer wrong_method = http_request(port_, http::verb::delete_, "/api/sessions");
  EXPECT_EQ(wrong_method.status, 405);
}

TEST_F(WebSocketServerTest, ThePageIsServedBesideTheApi) {
  HttpAnswer index = http_request(port_, http::verb::get, "/?session=abc");
  EXPECT_EQ(index.status, 200);
  EXPECT_EQ(index.content_type, "text/html; charset=utf-8");
  EXPECT_EQ(index.body, "<!doctype html><title>t</title>");
  EXPECT_EQ(http_request(port_, http::verb::get, "/healthz").status, 200);
  EXPECT_EQ(http_request(port_, http::verb::get, "/missing.js").status, 404);
  EXPECT_EQ(http_request(port_, http::verb::get, "/../index.html").status, 400);
  EXPECT_EQ(http_request(port_, http::verb::get, "/%2e%2e/index.html").status, 400);
}

TEST(WebSocketCloseCodes, MapGrpcCodes) {
  EXPECT_EQ(ws_close_code(0), 1000);
  EXPECT_EQ(ws_close_code(3), 1008);   // INVALID_ARGUMENT
  EXPECT_EQ(ws_close_code(5), 1008);   // NOT_FOUND
  EXPECT_EQ(ws_close_code(8), 1008);   // RESOURCE_EXHAUSTED
  EXPECT_EQ(ws_close_code(13), 1011);  // INTERNAL
  EXPECT_EQ(ws_close_code(14), 1013);  // UNAVAILABLE
  EXPECT_EQ(ws_close_reason(13, "session storage failed"), "13 INTERNAL: session storage failed");
}

TEST(WebSocketCloseCodes, ReasonsAreCutToACloseFrameAtAUtf8Boundary) {
  // 40 three-byte characters (120 bytes) after a 20-byte prefix: the cut falls inside one
  std::string message;
  for (int i = 0; i < 40; ++i) message += "\xe2\x82\xac";  // U+20AC
  const std::string reason = ws_close_reason(3, message);
  EXPECT_LE(reason.size(), kMaxCloseReasonBytes);
  EXPECT_EQ(reason.rfind("3 INVALID_ARGUMENT: ", 0), 0u);
  EXPECT_EQ((reason.size() - 20) % 3, 0u);  // whole characters only
  EXPECT_EQ(truncate_utf8("short"), "short");
}

}  // namespace
}  // namespace sculpt::net
