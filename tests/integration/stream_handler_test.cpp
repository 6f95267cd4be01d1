// StreamOptions::on_message (client/lib/session_client.h): a stream whose reader thread
// hands every message to a handler instead of queueing it, as the load generator's clients
// without a replica do. Against the real server: the handler sees the whole conversation in
// order on one thread that is not the caller's, next() only reports the end, and the
// stream's counts and final status are what a queueing stream would give.

#include <mutex>
#include <set>
#include <thread>

#include "integration/support.h"
#include "lib/events.h"

namespace sculpt::integration {
namespace {

class StreamHandler : public ServerTest {};

TEST_F(StreamHandler, GetsEveryMessageOnTheReaderThreadAndNextOnlyReportsTheEnd) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const v1::SessionInfo session = create_session();

  std::mutex mutex;
  std::vector<v1::ServerMessage::MessageCase> kinds;
  std::vector<std::uint64_t> acked, named_dabs;
  std::set<std::thread::id> threads;
  client::StreamOptions options;
  options.deadline = std::chrono::seconds(60);
  options.on_message = [&](client::Received&& r) {
    std::lock_guard lock(mutex);
    kinds.push_back(r.message.message_case());
    threads.insert(std::this_thread::get_id());
    if (r.message.has_ack()) acked.push_back(r.message.ack().client_seq());
    if (r.message.has_delta())
      for (const std::uint64_t dab : r.message.delta().dabs()) named_dabs.push_back(dab);
  };
  v1::Hello hello;
  hello.set_session_id(session.session_id());
  hello.set_display_name("ada");
  auto join = client_->join(hello, options);

  const v1::Vec3 at = sphere_point(0.0, 0.3);
  ASSERT_TRUE(join->send_event(client::make_begin(test_brush()), 1));
  ASSERT_TRUE(join->send_event(client::make_dab(at, at, /*client_seq=*/2), 2));
  ASSERT_TRUE(join->send_event(client::make_end(), 3));
  const auto answered = [&] {
    std::lock_guard lock(mutex);
    return acked.size() == 3 && !named_dabs.empty();
  };
  const auto deadline = Clock::now() + kWait;
  while (!answered() && Clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_TRUE(answered()) << "the handler did not see the acks and the delta";

  EXPECT_FALSE(join->next(std::chrono::milliseconds(0)).has_value())
      << "a handled message was also queued";
  EXPECT_EQ(join->queued(), 0u);
  const grpc::Status status = join->finish();
  EXPECT_TRUE(status.ok()) << describe(status);
  EXPECT_TRUE(join->ended());
  EXPECT_FALSE(join->next(std::chrono::milliseconds(0)).has_value());

  std::lock_guard lock(mutex);
  ASSERT_GE(kinds.size(), 5u);
  EXPECT_EQ(kinds[0], v1::ServerMessage::kJoined);
  EXPECT_EQ(kinds[1], v1::ServerMessage::kSnapshot);
  EXPECT_EQ(acked, (std::vector<std::uint64_t>{1, 2, 3}));
  EXPECT_EQ(named_dabs, (std::vector<std::uint64_t>{2}));
  EXPECT_EQ(join->received_count(), kinds.size());
  EXPECT_GT(join->received_bytes(), 0u);
  ASSERT_EQ(threads.size(), 1u) << "messages came on more than one thread";
  EXPECT_NE(*threads.begin(), std::this_thread::get_id());
}

}  // namespace
}  // namespace sculpt::integration
