// CreationLimit: N per address in any hour, each slot back an hour after it was taken,
// addresses independent, a failed creation's slot given back; gRPC peers and HTTP remotes
// reduce to the same address text.

#include "net/creation_limit.h"

#include <gtest/gtest.h>

namespace sculpt::net {
namespace {

using std::chrono::minutes;
using std::chrono::seconds;

TEST(CreationLimit, RefusesTheCreationBeyondTheLimitAndSaysWhenToRetry) {
  CreationLimit limit(3);
  const auto t0 = CreationLimit::Clock::time_point() + std::chrono::hours(10);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(limit.take("10.0.0.1", t0 + minutes(i)).ok()) << i;
  const grpc::Status refused = limit.take("10.0.0.1", t0 + minutes(10));
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  // the oldest slot (t0) comes back at t0 + 1 h: 50 minutes after the refusal
  EXPECT_NE(refused.error_message().find("try again in 3000 s"), std::string::npos)
      << refused.error_message();
  EXPECT_TRUE(limit.take("10.0.0.2", t0 + minutes(10)).ok()) << "another address has its own";
  EXPECT_FALSE(limit.take("10.0.0.1", t0 + minutes(59)).ok());
  EXPECT_TRUE(limit.take("10.0.0.1", t0 + minutes(60)).ok()) << "the first slot is back";
  EXPECT_FALSE(limit.take("10.0.0.1", t0 + minutes(60) + seconds(1)).ok());
}

TEST(CreationLimit, AGivenBackSlotCanBeTakenAgain) {
  CreationLimit limit(1);
  const auto t0 = CreationLimit::Clock::time_point() + std::chrono::hours(1);
  ASSERT_TRUE(limit.take("a", t0).ok());
  limit.give_back("a");
  EXPECT_TRUE(limit.take("a", t0).ok());
  EXPECT_FALSE(limit.take("a", t0).ok());
}

TEST(CreationLimit, ZeroMeansNoLimit) {
  CreationLimit limit(0);
  for (int i = 0; i < 100; ++i) EXPECT_TRUE(limit.take("a").ok());
}

TEST(CreationLimit, PeerAddressDropsTheSchemeAndThePort) {
  EXPECT_EQ(peer_address("ipv4:127.0.0.1:50123"), "127.0.0.1");
  EXPECT_EQ(peer_address("ipv6:[::1]:50123"), "::1");
  EXPECT_EQ(peer_address("unix:/tmp/s"), "unix:/tmp/s");
}

}  // namespace
}  // namespace sculpt::net
