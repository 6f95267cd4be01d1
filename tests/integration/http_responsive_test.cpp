// HTTP stays responsive (issue 14): two concurrent creations of a large base through
// POST /api/sessions run off the io threads, so /healthz keeps answering meanwhile (before,
// two icosphere:8 creations froze the HTTP port for 5.4 s). The bound is generous: the point
// is that /healthz no longer waits for a creation, which takes seconds.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <thread>

#include "integration/support.h"

namespace sculpt::integration {
namespace {

// POST /api/sessions with a JSON body; the status code (0: no answer within `timeout`).
int post_session(int port, const std::string& primitive, milliseconds timeout) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return 0;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  int status = 0;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0) {
    const std::string body = R"({"name":"big","base":{"primitive":")" + primitive + R"("}})";
    const std::string request =
        "POST /api/sessions HTTP/1.0\r\nHost: 127.0.0.1:" + std::to_string(port) +
        "\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) +
        "\r\n\r\n" + body;
    send(fd, request.data(), request.size(), MSG_NOSIGNAL);
    std::string answer;
    const auto deadline = Clock::now() + timeout;
    char buf[4096];
    while (answer.find("\r\n") == std::string::npos && Clock::now() < deadline) {
      pollfd pfd{fd, POLLIN, 0};
      if (poll(&pfd, 1, 100) <= 0) continue;
      const ssize_t n = recv(fd, buf, sizeof(buf), 0);
      if (n <= 0) break;
      answer.append(buf, static_cast<std::size_t>(n));
    }
    if (answer.rfind("HTTP/1.", 0) == 0 && answer.size() >= 12)
      status = std::stoi(answer.substr(9, 3));
  }
  close(fd);
  return status;
}

class HttpResponsive : public ServerTest {};

TEST_F(HttpResponsive, HealthzAnswersWhileTwoLargeSessionsAreCreated) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const int port = server_->http_port();
  std::atomic<int> done{0};
  int statuses[2] = {0, 0};
  std::vector<std::thread> creators;
  for (int i = 0; i < 2; ++i)
    creators.emplace_back([&, i] {
      statuses[i] = post_session(port, "icosphere:8", milliseconds(120000));
      ++done;
    });
  // poll /healthz until both creations are answered
  std::vector<double> healthz_ms;
  int failures = 0;
  const auto deadline = Clock::now() + milliseconds(120000);
  while (done < 2 && Clock::now() < deadline) {
    const auto t0 = Clock::now();
    const HttpResponse r = http_get(port, "/healthz", milliseconds(5000));
    healthz_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    if (r.status != 200) ++failures;
    std::this_thread::sleep_for(milliseconds(50));
  }
  for (std::thread& t : creators) t.join();
  EXPECT_EQ(statuses[0], 201);
  EXPECT_EQ(statuses[1], 201);
  EXPECT_EQ(failures, 0);
  ASSERT_GE(healthz_ms.size(), 5u) << "the creations were too quick to measure anything";
  const double worst = *std::max_element(healthz_ms.begin(), healthz_ms.end());
  std::cerr << "[ info ] /healthz during two icosphere:8 creations: " << healthz_ms.size()
            << " requests, median " << quantile(healthz_ms, 0.5) << " ms, p99 "
            << quantile(healthz_ms, 0.99) << " ms, max " << worst << " ms\n";
  EXPECT_LT(worst, 1000.0) << "/healthz waited for a creation";
  // the sessions exist and are whole
  const auto listed = operator_->list_sessions();
  ASSERT_TRUE(listed.ok()) << describe(listed.status);
  ASSERT_EQ(listed.value.sessions_size(), 2);
  for (const auto& s : listed.value.sessions()) EXPECT_EQ(s.faces(), 1310720u);
}

}  // namespace
}  // namespace sculpt::integration
