// Reconnecting with Hello.resume_after_seq / WatchRequest.resume_after_seq: a Delta of what
// changed when the server still can, a Snapshot when it cannot; the replica converges either way.

#include "integration/support.h"

namespace sculpt::integration {
namespace {

class Resume : public ServerTest {};

// Ada sculpts while bob follows, bob leaves at seq s1, ada sculpts more, bob comes back with
// resume_after_seq = s1 and his old replica.
TEST_F(Resume, ReconnectWithResumeAfterSeqGetsADeltaAndConverges) {
  // note: no checkpoint between bob's leaving and his return, so the server can give a delta
  auto args = default_args();
  args.insert(args.end(), {"--checkpoint-every", "1000000"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string id = create_session("icosphere:3").session_id();
  Participant a(*client_, id, "ada", 1000);
  ASSERT_TRUE(a.wait_ready());

  client::Replica kept;
  std::uint64_t s1 = 0;
  {
    Participant b(*client_, id, "bob", 2000);
    ASSERT_TRUE(b.wait_ready());
    ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(40, 0.3, 0.0, 2.0))));
    s1 = get_session(id).seq();
    ASSERT_TRUE(b.wait_replica_seq(s1));
    ASSERT_EQ(b.replica().seq(), s1);
    const grpc::Status st = b.stream().finish();
    EXPECT_TRUE(st.ok()) << "a client that half-closes should get OK, got " << describe(st);
    kept = b.replica();
  }
  ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(40, -0.3, 1.0, 3.0))));
  const v1::SessionInfo now = get_session(id);
  ASSERT_GT(now.seq(), s1);

  Participant b2(*client_, id, "bob", 3000, /*resume_after_seq=*/s1, kept);
  ASSERT_TRUE(b2.wait_ready());
  ASSERT_GE(b2.order.size(), 2u);
  EXPECT_EQ(b2.order[0], v1::ServerMessage::kJoined);
  EXPECT_EQ(b2.order[1], v1::ServerMessage::kDelta)
      << "resume_after_seq " << s1 << " with no re-grid or checkpoint since: expected a Delta";
  EXPECT_EQ(b2.snapshots, 0u);
  ASSERT_TRUE(b2.wait_replica_seq(now.seq()));
  EXPECT_EQ(b2.replica().seq(), now.seq());
  EXPECT_EQ(hex64(b2.replica().checksum()), hex64(now.mirror_checksum()))
      << "old replica + resume delta differs from the session";
  EXPECT_TRUE(b2.apply_errors.empty());

  // and it keeps following live changes
  ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(10, 0.0, 4.0, 5.0))));
  const v1::SessionInfo later = get_session(id);
  ASSERT_TRUE(b2.wait_replica_seq(later.seq()));
  EXPECT_EQ(hex64(b2.replica().checksum()), hex64(later.mirror_checksum()));

  // a viewer resumes the same way
  v1::WatchRequest wr;
  wr.set_session_id(id);
  wr.set_resume_after_seq(s1);
  auto viewer = client_->watch(wr, test_stream_options());
  client::Replica view = kept;
  std::vector<v1::ServerMessage::MessageCase> order;
  const auto deadline = Clock::now() + kWait;
  while (Clock::now() < deadline && view.seq() < later.seq()) {
    auto m = viewer->next(milliseconds(50));
    if (!m) {
      if (viewer->ended()) break;
      continue;
    }
    order.push_back(m->message_case());
    std::string error;
    EXPECT_TRUE(view.apply(*m, &error)) << error;
  }
  ASSERT_GE(order.size(), 2u) << "viewer status: "
                              << (viewer->status() ? describe(*viewer->status()) : "open");
  EXPECT_EQ(order[0], v1::ServerMessage::kJoined);
  EXPECT_EQ(order[1], v1::ServerMessage::kDelta);
  EXPECT_EQ(hex64(view.checksum()), hex64(later.mirror_checksum()));
}

TEST_F(Resume, UnknownResumePointGetsASnapshot) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session("icosphere:3").session_id();
  Participant a(*client_, id, "ada", 1000);
  ASSERT_TRUE(a.wait_ready());
  ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(10, 0.3, 0.0, 1.0))));
  const v1::SessionInfo now = get_session(id);
  // a seq the session never reached
  Participant b(*client_, id, "bob", 2000, /*resume_after_seq=*/1000000000);
  ASSERT_TRUE(b.wait_ready());
  ASSERT_GE(b.order.size(), 2u);
  EXPECT_EQ(b.order[1], v1::ServerMessage::kSnapshot)
      << "resume_after_seq beyond the session's seq must get a snapshot";
  EXPECT_EQ(b.replica().seq(), now.seq());
  EXPECT_EQ(hex64(b.replica().checksum()), hex64(now.mirror_checksum()));
}

TEST_F(Resume, ResumeOlderThanACheckpointStillConverges) {
  // note: with a checkpoint every 10 events the server may answer with a snapshot; either
  // answer is allowed, the replica must converge
  auto args = default_args();
  args.insert(args.end(), {"--checkpoint-every", "10"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string id = create_session("icosphere:3").session_id();
  Participant a(*client_, id, "ada", 1000);
  ASSERT_TRUE(a.wait_ready());
  client::Replica kept;
  std::uint64_t s1 = 0;
  {
    Participant b(*client_, id, "bob", 2000);
    ASSERT_TRUE(b.wait_ready());
    ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(5, 0.3, 0.0, 1.0))));
    s1 = get_session(id).seq();
    ASSERT_TRUE(b.wait_replica_seq(s1));
    b.stream().finish();
    kept = b.replica();
  }
  ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(40, -0.3, 1.0, 3.0))));
  const v1::SessionInfo now = get_session(id);
  Participant b2(*client_, id, "bob", 3000, s1, kept);
  ASSERT_TRUE(b2.wait_replica_seq(now.seq()));
  EXPECT_EQ(hex64(b2.replica().checksum()), hex64(now.mirror_checksum()));
  std::cerr << "[ info ] resume older than a checkpoint answered with a "
            << (b2.snapshots ? "Snapshot" : "Delta") << "\n";
}

}  // namespace
}  // namespace sculpt::integration
