// HttpServer on 127.0.0.1, port 0, driven by a plain POSIX socket so the bytes on the wire
// are exactly what a test writes: routing, keep-alive and pipelining, the server's own
// 400/413/431/500 answers, HEAD, bind failures, timeouts and a prompt stop().

#include "net/http_server.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "telemetry/log.h"
#include "telemetry/metrics.h"

namespace sculpt::net {
namespace {

using namespace std::chrono_literals;

struct ClientResponse {
  int status = 0;
  std::map<std::string, std::string> headers;  // names lower-cased
  std::string body;

  std::string header(const std::string& name) const {
    const auto it = headers.find(name);
    return it == headers.end() ? std::string() : it->second;
  }
};

// A plain blocking POSIX socket to 127.0.0.1; every receive gives up after 5 s, so a
// server bug fails the test instead of hanging it.
class Client {
 public:
  explicit Client(std::uint16_t port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    if (fd_ < 0) throw std::runtime_error("socket failed");
    set_timeout(5000ms);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(port);
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) != 0) {
      throw std::runtime_error("connect failed");
    }
  }
  ~Client() {
    if (fd_ >= 0) ::close(fd_);
  }
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  void set_timeout(std::chrono::milliseconds t) {
    timeval tv{};
    tv.tv_sec = static_cast<time_t>(t.count() / 1000);
    tv.tv_usec = static_cast<suseconds_t>(t.count() % 1000 * 1000);
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  }

  bool send_all(std::string_view data) {
    while (!data.empty()) {
      const ssize_t n = ::send(fd_, data.data(), data.size(), MSG_NOSIGNAL);
      if (n < 0) {
        if (errno == EINTR) continue;
        return false;
      }
      data.remove_prefix(static_cast<std::size_t>(n));
    }
    return true;
  }

  // One response (Content-Length framing; no body for HEAD). nullopt if the connection
  // closed or timed out first.
  std::optional<ClientResponse> read_response(bool head = false) {
    std::size_t header_end;
    while ((header_end = buffer_.find("\r\n\r\n")) == std::string::npos) {
      if (!fill()) return std::nullopt;
    }
    ClientResponse res;
    const std::string head_text = buffer_.substr(0, header_end);
    buffer_.erase(0, header_end + 4);
    std::size_t line_end = head_text.find("\r\n");
    const std::string status_line = head_text.substr(0, line_end);
    if (status_line.size() < 12 || !status_line.starts_with("HTTP/1.")) return std::nullopt;
    res.status = std::stoi(status_line.substr(9, 3));
    while (line_end != std::string::npos) {
      const std::size_t start = line_end + 2;
      line_end = head_text.find("\r\n", start);
      const std::string line = head_text.substr(start, line_end - start);
      const std::size_t colon = line.find(':');
      if (colon == std::string::npos) continue;
      std::string name = line.substr(0, colon);
      for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      std::size_t v = colon + 1;
      while (v < line.size() && line[v] == ' ') ++v;
      res.headers[name] = line.substr(v);
    }
    if (head) return res;
    const std::size_t length = std::stoul(
        res.header("content-length").empty() ? std::string("0") : res.header("content-length"));
    while (buffer_.size() < length) {
      if (!fill()) return std::nullopt;
    }
    res.body = buffer_.substr(0, length);
    buffer_.erase(0, length);
    return res;
  }

  std::optional<ClientResponse> get(const std::string& target) {
    if (!send_all("GET " + target + " HTTP/1.1\r\nHost: test\r\n\r\n")) return std::nullopt;
    return read_response();
  }

  // True once the server has closed the connection (EOF or reset) within the timeout;
  // bytes received first are kept for read_response().
  bool wait_closed(std::chrono::milliseconds timeout) {
    set_timeout(timeout);
    for (;;) {
      char buf[4096];
      const ssize_t n = ::recv(fd_, buf, sizeof(buf), 0);
      if (n == 0) return true;
      if (n < 0) {
        if (errno == EINTR) continue;
        return errno == ECONNRESET;
      }
      buffer_.append(buf, static_cast<std::size_t>(n));
    }
  }

  bool buffered_empty() const { return buffer_.empty(); }

 private:
  bool fill() {
    char buf[16384];
    for (;;) {
      const ssize_t n = ::recv(fd_, buf, sizeof(buf), 0);
      if (n > 0) {
        buffer_.append(buf, static_cast<std::size_t>(n));
        return true;
      }
      if (n < 0 && errno == EINTR) continue;
      return false;
    }
  }

  int fd_ = -1;
  std::string buffer_;
};

// /metrics renders a small registry; /echo answers the request back; /throw throws.
class HttpServerTest : public testing::Test {
 protected:
  void SetUp() override {
    // note: keep the handler-threw error lines out of the test output
    telemetry::set_log_sink([](std::string_view) {});
    registry_.counter("sculpt_test_total", "Test counter.").add(7);
    router_.add("GET", "/metrics", [this](const HttpRequest&) {
      calls_.fetch_add(1);
      HttpResponse res;
      res.content_type = std::string(telemetry::kPrometheusContentType);
      res.body = registry_.render();
      return res;
    });
    router_.add("POST", "/echo", [](const HttpRequest& req) {
      HttpResponse res;
      res.body = req.method + " " + std::string(req.path()) + " " + std::string(req.query()) + " " +
                 req.body;
      res.headers.emplace_back("X-Echo", "1");
      return res;
    });
    router_.add("GET", "/throw", [](const HttpRequest&) -> HttpResponse {
      throw std::runtime_error("handler failed");
    });
  }
  void TearDown() override { telemetry::set_log_sink(nullptr); }

  std::unique_ptr<HttpServer> start(const HttpServerOptions& options = {}) {
    std::string error;
    auto server = HttpServer::start("127.0.0.1", 0, router_, &error, options);
    EXPECT_NE(server, nullptr) << error;
    return server;
  }

  telemetry::Registry registry_;
  HttpRouter router_;
  std::atomic<int> calls_{0};
};

TEST_F(HttpServerTest, ServesTheHandlersBody) {
  auto server = start();
  ASSERT_TRUE(server);
  EXPECT_NE(server->port(), 0);
  Client client(server->port());
  const auto res = client.get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->body, registry_.render());
  EXPECT_EQ(res->header("content-type"), telemetry::kPrometheusContentType);
  EXPECT_EQ(res->header("content-length"), std::to_string(res->body.size()));
  EXPECT_EQ(res->header("server"), "sculpt-server");
}

TEST_F(HttpServerTest, RouterAnswers404ForUnknownPathsAnd405ForOtherMethods) {
  auto server = start();
  ASSERT_TRUE(server);
  Client client(server->port());
  const auto missing = client.get("/nope");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  ASSERT_TRUE(client.send_all("DELETE /metrics HTTP/1.1\r\nHost: t\r\n\r\n"));
  const auto wrong = client.read_response();
  ASSERT_TRUE(wrong);
  EXPECT_EQ(wrong->status, 405);
  EXPECT_EQ(wrong->header("allow"), "GET, HEAD");
  // a query string does not change the route
  const auto with_query = client.get("/metrics?debug=1");
  ASSERT_TRUE(with_query);
  EXPECT_EQ(with_query->status, 200);
}

TEST_F(HttpServerTest, PassesMethodTargetAndBodyAndExtraHeaders) {
  auto server = start();
  ASSERT_TRUE(server);
  Client client(server->port());
  ASSERT_TRUE(
      client.send_all("POST /echo?x=1&y=2 HTTP/1.1\r\nHost: t\r\nContent-Length: 5\r\n\r\nhello"));
  const auto res = client.read_response();
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->body, "POST /echo x=1&y=2 hello");
  EXPECT_EQ(res->header("x-echo"), "1");
  EXPECT_EQ(res->header("content-type"), "text/plain; charset=utf-8");
  // chunked bodies are reassembled
  ASSERT_TRUE(
      client.send_all("POST /echo HTTP/1.1\r\nHost: t\r\nTransfer-Encoding: chunked\r\n\r\n"
                      "3\r\nabc\r\n2\r\nde\r\n0\r\n\r\n"));
  const auto chunked = client.read_response();
  ASSERT_TRUE(chunked);
  EXPECT_EQ(chunked->body, "POST /echo  abcde");
}

TEST_F(HttpServerTest, KeepAliveServesSequentialRequestsOnOneConnection) {
  auto server = start();
  ASSERT_TRUE(server);
  Client client(server->port());
  const auto first = client.get("/metrics");
  ASSERT_TRUE(first);
  EXPECT_EQ(first->status, 200);
  const auto second = client.get("/metrics");
  ASSERT_TRUE(second);
  EXPECT_EQ(second->status, 200);
  EXPECT_EQ(second->body, first->body);
  // pipelined: two requests in one send, answered in order
  ASSERT_TRUE(
      client.send_all("GET /nope HTTP/1.1\r\nHost: t\r\n\r\n"
                      "GET /metrics HTTP/1.1\r\nHost: t\r\n\r\n"));
  const auto third = client.read_response();
  const auto fourth = client.read_response();
  ASSERT_TRUE(third && fourth);
  EXPECT_EQ(third->status, 404);
  EXPECT_EQ(fourth->status, 200);
  EXPECT_EQ(calls_.load(), 3);
}

TEST_F(HttpServerTest, ConnectionCloseAndHttp10CloseAfterTheResponse) {
  auto server = start();
  ASSERT_TRUE(server);
  {
    Client client(server->port());
    ASSERT_TRUE(client.send_all("GET /metrics HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n"));
    const auto res = client.read_response();
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200);
    EXPECT_EQ(res->header("connection"), "close");
    EXPECT_TRUE(client.wait_closed(2000ms));
  }
  {
    Client client(server->port());
    ASSERT_TRUE(client.send_all("GET /metrics HTTP/1.0\r\n\r\n"));
    const auto res = client.read_response();
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200);
    EXPECT_TRUE(client.wait_closed(2000ms));
  }
}

TEST_F(HttpServerTest, OversizedRequestGets413) {
  HttpServerOptions options;
  options.max_request_bytes = 1 << 20;
  auto server = start(options);
  ASSERT_TRUE(server);
  Client client(server->port());
  // the declared length is refused before the body is read; part of it is on the wire
  ASSERT_TRUE(client.send_all("POST /echo HTTP/1.1\r\nHost: t\r\nContent-Length: 2097152\r\n\r\n"));
  ASSERT_TRUE(client.send_all(std::string(64 << 10, 'x')));
  const auto res = client.read_response();
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 413);
  EXPECT_EQ(res->header("connection"), "close");
  EXPECT_TRUE(client.wait_closed(5000ms));

  // exactly at the limit is fine
  Client ok(server->port());
  const std::string body(options.max_request_bytes, 'y');
  ASSERT_TRUE(ok.send_all("POST /echo HTTP/1.1\r\nHost: t\r\nContent-Length: " +
                          std::to_string(body.size()) + "\r\n\r\n" + body));
  const auto accepted = ok.read_response();
  ASSERT_TRUE(accepted);
  EXPECT_EQ(accepted->status, 200);
  EXPECT_EQ(accepted->body.size(), std::string("POST /echo  ").size() + body.size());
}

TEST_F(HttpServerTest, OversizedChunkedBodyGets413) {
  HttpServerOptions options;
  options.max_request_bytes = 1000;
  auto server = start(options);
  ASSERT_TRUE(server);
  Client client(server->port());
  ASSERT_TRUE(
      client.send_all("POST /echo HTTP/1.1\r\nHost: t\r\nTransfer-Encoding: chunked\r\n\r\n"
                      "400\r\n" +
                      std::string(0x400, 'z') + "\r\n0\r\n\r\n"));
  const auto res = client.read_response();
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 413);
}

TEST_F(HttpServerTest, OversizedHeaderGets431) {
  auto server = start();
  ASSERT_TRUE(server);
  Client client(server->port());
  ASSERT_TRUE(client.send_all(
      "GET /metrics HTTP/1.1\r\nHost: t\r\nX-Big: " + std::string(64 << 10, 'h') + "\r\n\r\n"));
  const auto res = client.read_response();
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 431);
}

TEST_F(HttpServerTest, MalformedRequestsGet400) {
  auto server = start();
  ASSERT_TRUE(server);
  for (const std::string& bad :
       {std::string("GARBAGE\r\n\r\n"), std::string("GET /metrics HTTP/9\r\n\r\n"),
        std::string("GET /metrics HTTP/1.1\r\nNo colon here\r\n\r\n"),
        std::string("POST /echo HTTP/1.1\r\nContent-Length: abc\r\n\r\n"),
        std::string("POST /echo HTTP/1.1\r\nTransfer-Encoding: chunked"
                    "\r\n\r\nzz\r\n")}) {
    Client client(server->port());
    ASSERT_TRUE(client.send_all(bad));
    const auto res = client.read_response();
    ASSERT_TRUE(res) << bad;
    EXPECT_EQ(res->status, 400) << bad;
    EXPECT_TRUE(client.wait_closed(5000ms)) << bad;
  }
  // the server is still fine
  Client client(server->port());
  const auto res = client.get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST_F(HttpServerTest, HandlerExceptionGets500AndTheConnectionSurvives) {
  auto server = start();
  ASSERT_TRUE(server);
  Client client(server->port());
  const auto res = client.get("/throw");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 500);
  const auto after = client.get("/metrics");
  ASSERT_TRUE(after);
  EXPECT_EQ(after->status, 200);
}

TEST_F(HttpServerTest, HandlerStatusOutOfRangeGets500) {
  router_.add("GET", "/bad-status", [](const HttpRequest&) {
    return HttpResponse{42, "", "x", {}};
  });
  router_.add("GET", "/no-content", [](const HttpRequest&) {
    return HttpResponse{204, "", "dropped", {}};
  });
  auto server = start();
  ASSERT_TRUE(server);
  Client client(server->port());
  const auto bad = client.get("/bad-status");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 500);
  const auto empty = client.get("/no-content");
  ASSERT_TRUE(empty);
  EXPECT_EQ(empty->status, 204);
  EXPECT_EQ(empty->body, "");
  const auto after = client.get("/metrics");  // no stray body bytes in between
  ASSERT_TRUE(after);
  EXPECT_EQ(after->status, 200);
}

TEST_F(HttpServerTest, HeadersThatWouldSplitTheResponseAreDropped) {
  router_.add("GET", "/headers", [](const HttpRequest&) {
    HttpResponse res;
    res.body = "ok";
    res.headers = {{"X-Ok", "1"}, {"X-Bad", "a\r\nInjected: yes"}, {"Bad Name", "v"}, {"", "v"}};
    return res;
  });
  auto server = start();
  ASSERT_TRUE(server);
  Client client(server->port());
  const auto res = client.get("/headers");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->header("x-ok"), "1");
  EXPECT_EQ(res->headers.count("x-bad"), 0u);
  EXPECT_EQ(res->headers.count("injected"), 0u);
  EXPECT_EQ(res->body, "ok");
}

TEST_F(HttpServerTest, HeadSendsTheGetHeadersWithoutABody) {
  auto server = start();
  ASSERT_TRUE(server);
  Client client(server->port());
  ASSERT_TRUE(client.send_all("HEAD /metrics HTTP/1.1\r\nHost: t\r\n\r\n"));
  const auto head = client.read_response(/*head=*/true);
  ASSERT_TRUE(head);
  EXPECT_EQ(head->status, 200);
  EXPECT_EQ(head->header("content-length"), std::to_string(registry_.render().size()));
  // the next response starts right away: no body bytes were sent after the HEAD headers
  const auto get = client.get("/metrics");
  ASSERT_TRUE(get);
  EXPECT_EQ(get->status, 200);
  EXPECT_EQ(get->body, registry_.render());
}

TEST_F(HttpServerTest, BindToAPortInUseFailsWithAMessage) {
  auto first = start();
  ASSERT_TRUE(first);
  std::string error;
  auto second = HttpServer::start("127.0.0.1", first->port(), router_, &error);
  EXPECT_EQ(second, nullptr);
  EXPECT_NE(error.find("127.0.0.1:" + std::to_string(first->port())), std::string::npos) << error;
  EXPECT_NE(error.find("in use"), std::string::npos) << error;
  // the first server is unaffected
  Client client(first->port());
  const auto res = client.get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST_F(HttpServerTest, BadBindAddressFailsWithAMessage) {
  std::string error;
  EXPECT_EQ(HttpServer::start("not a host name!", 0, router_, &error), nullptr);
  EXPECT_NE(error.find("not a host name!"), std::string::npos) << error;
  error.clear();
  // a well-formed address that is not this machine's
  EXPECT_EQ(HttpServer::start("192.0.2.1", 0, router_, &error), nullptr);
  EXPECT_FALSE(error.empty());
  EXPECT_EQ(HttpServer::start("127.0.0.1", 0, HttpHandler(), nullptr), nullptr);  // no handler
}

TEST_F(HttpServerTest, StopWithOpenIdleConnectionsReturnsPromptly) {
  auto server = start();  // default 30 s read timeout: stop() must not wait for it
  ASSERT_TRUE(server);
  Client used(server->port());
  ASSERT_TRUE(used.get("/metrics"));  // accepted, now idle in keep-alive
  Client idle(server->port());        // connected, nothing sent
  std::this_thread::sleep_for(50ms);
  const auto t0 = std::chrono::steady_clock::now();
  server->stop();
  const auto elapsed = std::chrono::steady_clock::now() - t0;
  EXPECT_LT(elapsed, 2s);
  EXPECT_TRUE(used.wait_closed(2000ms));
  EXPECT_TRUE(idle.wait_closed(2000ms));
  server->stop();  // idempotent
  server.reset();  // and the destructor after stop()
}

TEST_F(HttpServerTest, ConcurrentStopsAndDestructorWithoutStop) {
  auto server = start();
  ASSERT_TRUE(server);
  Client client(server->port());
  ASSERT_TRUE(client.get("/metrics"));
  std::thread a([&] { server->stop(); });
  std::thread b([&] { server->stop(); });
  a.join();
  b.join();
  EXPECT_TRUE(client.wait_closed(2000ms));
  auto other = start();
  ASSERT_TRUE(other);
  Client c2(other->port());
  ASSERT_TRUE(c2.get("/metrics"));
  other.reset();  // the destructor stops
  EXPECT_TRUE(c2.wait_closed(2000ms));
}

TEST_F(HttpServerTest, IdleConnectionIsClosedAfterTheReadTimeout) {
  HttpServerOptions options;
  options.read_timeout = 200ms;
  auto server = start(options);
  ASSERT_TRUE(server);
  Client client(server->port());
  ASSERT_TRUE(client.get("/metrics"));
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_TRUE(client.wait_closed(3000ms));
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s);
  // a slow request (headers never finished) is cut off the same way
  Client slow(server->port());
  ASSERT_TRUE(slow.send_all("GET /metrics HTTP/1.1\r\nHost:"));
  EXPECT_TRUE(slow.wait_closed(3000ms));
}

TEST_F(HttpServerTest, TwoIoThreadsServeConcurrentClients) {
  HttpServerOptions options;
  options.io_threads = 2;
  auto server = start(options);
  ASSERT_TRUE(server);
  constexpr int kClients = 4;
  constexpr int kRequests = 50;
  std::atomic<int> ok{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kClients; ++t) {
    threads.emplace_back([&] {
      Client client(server->port());
      for (int i = 0; i < kRequests; ++i) {
        const auto res = client.get("/metrics");
        if (res && res->status == 200) ok.fetch_add(1);
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(ok.load(), kClients * kRequests);
  EXPECT_EQ(calls_.load(), kClients * kRequests);
}

}  // namespace
}  // namespace sculpt::net
