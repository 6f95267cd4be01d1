#include "lib/connection.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <string>
#include <utility>

#include "support/ports.h"

namespace sculpt::client {
namespace {

using std::chrono::milliseconds;

TEST(ConnectionBackoff, GrowsGeometricallyUpToTheCap) {
  ReconnectPolicy p;
  p.initial_backoff = milliseconds(100);
  p.max_backoff = milliseconds(1000);
  p.multiplier = 2.0;
  EXPECT_EQ(backoff_delay(p, 0), milliseconds(100));
  EXPECT_EQ(backoff_delay(p, 1), milliseconds(200));
  EXPECT_EQ(backoff_delay(p, 3), milliseconds(800));
  EXPECT_EQ(backoff_delay(p, 4), milliseconds(1000));
  // no overflow however many attempts
  EXPECT_EQ(backoff_delay(p, 100000), milliseconds(1000));
}

TEST(ConnectionBackoff, DegenerateSettingsStayBounded) {
  ReconnectPolicy p;
  p.initial_backoff = milliseconds(50);
  p.max_backoff = milliseconds(400);
  p.multiplier = 0.5;  // below 1: treated as 1 (constant backoff)
  EXPECT_EQ(backoff_delay(p, 0), milliseconds(50));
  EXPECT_EQ(backoff_delay(p, 10), milliseconds(50));
  p.initial_backoff = milliseconds(-5);
  EXPECT_EQ(backoff_delay(p, 3), milliseconds(0));
}

// No server: open() fails at once with gRPC's UNAVAILABLE and is not retried.
TEST(Connection, OpenWithoutAServerFailsFastWithUnavailable) {
  ConnectionOptions o;
  // note: strings are move-assigned; assigning a literal here trips a g++ 12 -Wrestrict false
  // positive (GCC PR 105329)
  o.target = std::string("127.0.0.1:") + std::to_string(test::free_loopback_port());
  o.session_id = std::string("s");
  o.open_timeout = milliseconds(5000);
  grpc::Status st;
  const auto started = std::chrono::steady_clock::now();
  EXPECT_EQ(Connection::open(o, &st), nullptr);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAVAILABLE) << st.error_message();
  EXPECT_LT(std::chrono::steady_clock::now() - started, std::chrono::seconds(4));
}

TEST(Connection, StateNames) {
  EXPECT_STREQ(connection_state_name(ConnectionState::kLive), "live");
  EXPECT_STREQ(connection_state_name(ConnectionState::kReconnecting), "reconnecting");
  EXPECT_STREQ(connection_state_name(ConnectionState::kClosed), "closed");
  EXPECT_STREQ(connection_state_name(ConnectionState::kFailed), "failed");
}

}  // namespace
}  // namespace sculpt::client
