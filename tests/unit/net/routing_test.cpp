// Routing (net/routing.h): the replica id a header can carry, the routing key of /ws's
// query, the refusal of a call whose session differs from its routing key; and the keepalive
// thread of gRPC streams (net/stream_keepalive.h).

#include "net/routing.h"

#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <string>
#include <vector>

#include "net/stream_keepalive.h"

namespace sculpt::net {
namespace {

TEST(Routing, ReplicaIdsAreWhatAHeaderCarries) {
  EXPECT_TRUE(is_valid_replica_id("r1"));
  EXPECT_TRUE(is_valid_replica_id("sculpt-2_eu"));
  EXPECT_TRUE(is_valid_replica_id(std::string(64, 'a')));
  EXPECT_FALSE(is_valid_replica_id(""));
  EXPECT_FALSE(is_valid_replica_id(std::string(65, 'a')));
  EXPECT_FALSE(is_valid_replica_id("host.example.org"));
  EXPECT_FALSE(is_valid_replica_id("a b"));
  EXPECT_FALSE(is_valid_replica_id("r1\r\nx-evil: 1")) << "no header splitting";

  EXPECT_EQ(sanitize_replica_id("host.example.org"), "host-example-org");
  EXPECT_EQ(sanitize_replica_id(""), "replica");
  EXPECT_EQ(sanitize_replica_id(std::string(100, 'x')).size(), 64u);
  for (const std::string& raw :
       std::vector<std::string>{"a.b", "\xc3\xa9t\xc3\xa9", "x y\tz", std::string(300, '.')})
    EXPECT_TRUE(is_valid_replica_id(sanitize_replica_id(raw))) << raw;
}

TEST(Routing, TheDefaultIdKeepsThePortWhole) {
  const std::string id = default_replica_id(50051);
  EXPECT_TRUE(is_valid_replica_id(id)) << id;
  EXPECT_TRUE(id.ends_with("-50051")) << id << ": replicas on one host differ by port";
  EXPECT_NE(default_replica_id(50051), default_replica_id(50052));
}

TEST(Routing, QueryParametersArePercentDecoded) {
  EXPECT_EQ(query_param("session=abc", "session"), "abc");
  EXPECT_EQ(query_param("x=1&session=abc&y=2", "session"), "abc");
  EXPECT_EQ(query_param("sessionx=1&session=b", "session"), "b") << "whole names only";
  EXPECT_EQ(query_param("session=a%2Db+c", "session"), "a-b c");
  EXPECT_EQ(query_param("session=bad%zz", "session"), "bad%zz") << "a bad escape stays as sent";
  EXPECT_EQ(query_param("session", "session"), "");
  EXPECT_EQ(query_param("other=1", "session"), "");
  EXPECT_EQ(query_param("", "session"), "");
  EXPECT_EQ(query_param("a=1&session=first&session=second", "session"), "first");
}

TEST(Routing, ASessionOtherThanTheRoutingKeyIsRefusedNamingBoth) {
  EXPECT_TRUE(check_routing_key("", "abc", "metadata x-sculpt-session").ok()) << "no key: no check";
  EXPECT_TRUE(check_routing_key("abc", "abc", "metadata x-sculpt-session").ok());
  const grpc::Status s = check_routing_key("abc", "xyz", "/ws?session=");
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("'xyz'"), std::string::npos) << s.error_message();
  EXPECT_NE(s.error_message().find("'abc'"), std::string::npos) << s.error_message();
  EXPECT_NE(s.error_message().find("/ws?session="), std::string::npos) << s.error_message();
  // note: a 10 KB id is quoted to 100 bytes, as every echo of client text is
  const grpc::Status long_id = check_routing_key("abc", std::string(10240, 'x'), "metadata");
  EXPECT_LT(long_id.error_message().size(), 400u);
}

// Counts its ticks; waits (bounded) for a number of them.
struct TickCounter {
  std::mutex mutex;
  std::condition_variable cv;
  int ticks = 0;
  void tick() {
    std::lock_guard lock(mutex);
    ++ticks;
    cv.notify_all();
  }
  bool wait_for(int n) {
    std::unique_lock lock(mutex);
    return cv.wait_for(lock, std::chrono::seconds(10), [&] { return ticks >= n; });
  }
  int count() {
    std::lock_guard lock(mutex);
    return ticks;
  }
};

TEST(StreamKeepAlive, TicksEveryEntryUntilItIsRemoved) {
  StreamKeepAlive keepalive(std::chrono::milliseconds(8));
  TickCounter a, b;
  auto entry_a = keepalive.add([&a] { a.tick(); });
  auto entry_b = keepalive.add([&b] { b.tick(); });
  ASSERT_TRUE(a.wait_for(2));
  ASSERT_TRUE(b.wait_for(2));
  keepalive.remove(entry_a);
  const int after_remove = a.count();
  // b's ticks are the clock: three more rounds ran, none of them reached a
  const int b_now = b.count();
  ASSERT_TRUE(b.wait_for(b_now + 3));
  EXPECT_EQ(a.count(), after_remove);
  keepalive.remove(nullptr);  // ignored
}

TEST(StreamKeepAlive, ZeroRunsNothing) {
  StreamKeepAlive keepalive(std::chrono::milliseconds(0));
  std::atomic<int> ticks{0};
  auto entry = keepalive.add([&ticks] { ++ticks; });
  keepalive.remove(entry);
  EXPECT_EQ(ticks.load(), 0);
}

}  // namespace
}  // namespace sculpt::net
