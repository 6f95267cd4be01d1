// Hostile input against the real server (issue 14, "Input that is accepted today and should
// not be"): each case asserts the status code and message, that the server still answers, and
// that a healthy session stroked by an honest participant keeps the fingerprint the offline
// replay gives.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "integration/support.h"

namespace sculpt::integration {
namespace {

// An honest participant's session beside the attack: stroked before the hostile case and
// again after it; its mesh must be what the offline replay of those strokes gives.
class HealthySession {
 public:
  explicit HealthySession(client::SessionClient& client, const std::string& id)
      : id_(id), p_(client, id, "honest", 1) {}

  ::testing::AssertionResult stroke(double lat) {
    if (!p_.wait_ready())
      return ::testing::AssertionFailure() << "the honest participant got no snapshot";
    const auto events = integration::stroke(test_brush(), arc_dabs(12, lat, 0.0, 1.2));
    if (!send_all(p_, events)) return ::testing::AssertionFailure() << "unanswered events";
    if (!p_.errors.empty())
      return ::testing::AssertionFailure() << "refused: " << p_.errors.begin()->second.message();
    events_.insert(events_.end(), events.begin(), events.end());
    return ::testing::AssertionSuccess();
  }

  // The server's fingerprint of the session against the offline replay.
  ::testing::AssertionResult matches_replay(client::SessionClient& client, const std::string& dir) {
    const auto info = client.get_session(id_);
    if (!info.ok()) return ::testing::AssertionFailure() << "GetSession: " << describe(info.status);
    std::string error;
    const auto expected = replay_fingerprint("icosphere:2", events_, dir, &error);
    if (!expected) return ::testing::AssertionFailure() << "replay: " << error;
    if (info.value.mesh_fingerprint() != *expected)
      return ::testing::AssertionFailure() << "fingerprint " << hex64(info.value.mesh_fingerprint())
                                           << ", the offline replay gives " << hex64(*expected);
    return ::testing::AssertionSuccess();
  }

 private:
  std::string id_;
  Participant p_;
  std::vector<v1::StrokeEvent> events_;
};

class HostileInput : public ServerTest {
 protected:
  void SetUp() override {
    ASSERT_NO_FATAL_FAILURE(start_server());
    const std::string id = create_session("icosphere:2", "healthy").session_id();
    healthy_ = std::make_unique<HealthySession>(*client_, id);
    ASSERT_TRUE(healthy_->stroke(0.3));
  }

  // After the hostile case: the server answers, the honest participant strokes on, and the
  // healthy session is what the replay says.
  void expect_server_unharmed() {
    const HttpResponse health = http_get(server_->http_port(), "/healthz");
    EXPECT_EQ(health.status, 200) << health.error;
    EXPECT_TRUE(healthy_->stroke(-0.3));
    EXPECT_TRUE(healthy_->matches_replay(*client_, server_->data_dir()));
  }

  v1::CreateSessionRequest upload(const std::string& obj) {
    v1::CreateSessionRequest r;
    r.set_name("hostile upload");
    r.mutable_base()->mutable_upload()->set_format(v1::UploadedMesh::FORMAT_OBJ);
    r.mutable_base()->mutable_upload()->set_data(obj);
    return r;
  }

  v1::CreateSessionRequest primitive(const std::string& spec) {
    v1::CreateSessionRequest r;
    r.set_name("hostile primitive");
    r.mutable_base()->set_primitive(spec);
    return r;
  }

  std::unique_ptr<HealthySession> healthy_;
};

std::string contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos ? "" : "'" + text + "' lacks '" + part + "'";
}

TEST_F(HostileInput, AnUploadWhoseExtentOverflowsIsRefusedNamingTheExtent) {
  // finite coordinates whose bounding box is 6e38 wide: an infinite extent in float
  const std::string obj =
      "v 3e38 3e38 3e38\nv -3e38 -3e38 3e38\nv -3e38 3e38 -3e38\nv 3e38 -3e38 -3e38\n"
      "f 1 2 3\nf 1 4 2\nf 1 3 4\nf 2 4 3\n";
  const auto r = client_->create_session(upload(obj));
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << describe(r.status);
  EXPECT_EQ(contains(r.status.error_message(), "mesh extent 6e+38 along x"), "");
  EXPECT_EQ(contains(r.status.error_message(), "within +-1e+09"), "");
  // a primitive placed out there is refused the same way
  const auto far = client_->create_session(primitive("icosphere:1@3e38,0,0"));
  EXPECT_EQ(far.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << describe(far.status);
  EXPECT_EQ(contains(far.status.error_message(), "mesh extent"), "");
  const auto listed = operator_->list_sessions();
  ASSERT_TRUE(listed.ok());
  EXPECT_EQ(listed.value.sessions_size(), 1) << "a refused upload created a session";
  expect_server_unharmed();
}

TEST_F(HostileInput, AZeroAreaFaceIsRefusedWithItsIndex) {
  // two triangles on the edge (1, 2); the second's third corner is that edge's midpoint, so
  // its corners lie on one line: face 1 has zero area (and no normal to sculpt along)
  const std::string obj =
      "v 0 0 0\nv 2 0 0\nv 0 2 0\nv 1 0 0\n"
      "f 1 3 2\nf 1 2 4\n";
  const auto r = client_->create_session(upload(obj));
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << describe(r.status);
  EXPECT_EQ(contains(r.status.error_message(), "face 1 has zero area"), "");
  expect_server_unharmed();
}

TEST_F(HostileInput, TenKilobytesOfClientTextAreQuotedToAHundredBytes) {
  const std::string junk(10 * 1024, 'x');
  const auto spec = client_->create_session(primitive("icosphere:" + junk));
  EXPECT_EQ(spec.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << describe(spec.status);
  EXPECT_LT(spec.status.error_message().size(), 400u) << spec.status.error_message().size();
  EXPECT_EQ(contains(spec.status.error_message(), "(10250 bytes)"), "");
  const auto position = client_->create_session(primitive("cube@" + junk));
  EXPECT_EQ(position.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_LT(position.status.error_message().size(), 400u) << position.status.error_message();
  // a session id is client text too, on every call that names one
  const auto info = client_->get_session(junk);
  EXPECT_EQ(info.status.error_code(), grpc::StatusCode::NOT_FOUND) << describe(info.status);
  EXPECT_LT(info.status.error_message().size(), 200u) << info.status.error_message();
  EXPECT_EQ(contains(info.status.error_message(), "(10240 bytes)"), "");
  v1::Hello hello;
  hello.set_session_id(junk);
  hello.set_display_name("x");
  auto join = client_->join(hello, test_stream_options());
  ASSERT_TRUE(join->wait_ended(kWait));
  EXPECT_EQ(join->status()->error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_LT(join->status()->error_message().size(), 200u);
  expect_server_unharmed();
}

TEST_F(HostileInput, AJoinThatNeverSaysHelloEndsAfterTenSeconds) {
  // note: a stream that never says Hello would otherwise hold its connection for good
  const auto opened = Clock::now();
  auto silent = client_->open_join(test_stream_options());
  ASSERT_TRUE(silent->wait_ended(milliseconds(15000)));
  const double after_s = std::chrono::duration<double>(Clock::now() - opened).count();
  EXPECT_EQ(silent->status()->error_code(), grpc::StatusCode::INVALID_ARGUMENT)
      << describe(*silent->status());
  EXPECT_EQ(silent->status()->error_message(), "no Hello within 10 s of the stream's start");
  EXPECT_GE(after_s, 9.5);
  expect_server_unharmed();
}

TEST_F(HostileInput, AJoinMessageAboveOneMebibyteEndsTheStream) {
  const std::string id = create_session("icosphere:1", "target").session_id();
  Participant p(*client_, id, "stuffer", 1000);
  ASSERT_TRUE(p.wait_ready());
  // a cursor padded with 2 MiB of an unknown field: legal protobuf, far above the cap
  v1::ClientMessage m;
  *m.mutable_cursor()->mutable_position() = client::vec3(0, 0, 1);
  m.GetReflection()->MutableUnknownFields(&m)->AddLengthDelimited(1000, std::string(2 << 20, 'x'));
  ASSERT_TRUE(p.stream().send(m));
  ASSERT_TRUE(p.pump_until([&] { return p.stream().status().has_value(); }));
  const grpc::Status status = *p.stream().status();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << describe(status);
  EXPECT_EQ(contains(status.error_message(), "above the limit of 1048576"), "");
  expect_server_unharmed();
}

TEST_F(HostileInput, AnUploadAboveOneMebibyteIsStillAccepted) {
  // the Join cap must not apply to CreateSession, whose limit is --max-upload-bytes
  const std::string id = create_session("icosphere:6", "big").session_id();
  const auto exported = client_->export_mesh(id, v1::UploadedMesh::FORMAT_OBJ);
  ASSERT_TRUE(exported.ok()) << describe(exported.status);
  ASSERT_GT(exported.value.data().size(), std::size_t{1} << 20);
  const auto r = client_->create_session(upload(exported.value.data()));
  ASSERT_TRUE(r.ok()) << describe(r.status);
  EXPECT_EQ(r.value.faces(), 81920u);
  expect_server_unharmed();
}

// One upgrade request on a raw socket; the status line and headers of the answer.
std::string upgrade(int port, const std::string& extra_headers) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return std::string("socket: ") + std::strerror(errno);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string answer;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0) {
    const std::string request = "GET /ws HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) +
                                "\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                                "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                                "Sec-WebSocket-Version: 13\r\n" +
                                extra_headers + "\r\n";
    send(fd, request.data(), request.size(), MSG_NOSIGNAL);
    const auto deadline = Clock::now() + milliseconds(5000);
    char buf[4096];
    while (answer.find("\r\n\r\n") == std::string::npos && Clock::now() < deadline) {
      pollfd pfd{fd, POLLIN, 0};
      if (poll(&pfd, 1, 100) <= 0) continue;
      const ssize_t n = recv(fd, buf, sizeof(buf), 0);
      if (n <= 0) break;
      answer.append(buf, static_cast<std::size_t>(n));
    }
  }
  close(fd);
  return answer.substr(0, answer.find("\r\n\r\n"));
}

TEST_F(HostileInput, WebSocketsFromForeignOriginsAreRefusedBeforeTheUpgrade) {
  const int port = server_->http_port();
  const std::string own = "http://127.0.0.1:" + std::to_string(port);
  EXPECT_EQ(upgrade(port, "Origin: http://evil.example\r\n").rfind("HTTP/1.1 403", 0), 0u);
  EXPECT_EQ(upgrade(port, "Origin: null\r\n").rfind("HTTP/1.1 403", 0), 0u);
  // the page's own origin, and a client that is no browser (no Origin), are let in
  EXPECT_EQ(upgrade(port, "Origin: " + own + "\r\n").rfind("HTTP/1.1 101", 0), 0u);
  EXPECT_EQ(upgrade(port, "").rfind("HTTP/1.1 101", 0), 0u);
  expect_server_unharmed();
}

TEST_F(HostileInput, AllowOriginAddsAnOrigin) {
  ServerProcess* other = start_extra_server(
      {"--allow-origin", "https://sculpt.example.org", "--allow-origin", "http://localhost:5173"});
  ASSERT_NE(other, nullptr);
  const int port = other->http_port();
  EXPECT_EQ(upgrade(port, "Origin: https://sculpt.example.org\r\n").rfind("HTTP/1.1 101", 0), 0u);
  EXPECT_EQ(upgrade(port, "Origin: http://LOCALHOST:5173\r\n").rfind("HTTP/1.1 101", 0), 0u);
  EXPECT_EQ(upgrade(port, "Origin: https://evil.example.org\r\n").rfind("HTTP/1.1 403", 0), 0u);
  expect_server_unharmed();
}

}  // namespace
}  // namespace sculpt::integration
