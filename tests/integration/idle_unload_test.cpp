// --idle-unload SECONDS: a session nobody is in is dropped from memory, stays listed, and
// comes back on demand (GetSession, Join, Watch, Export) bit-identical: its fingerprint is the
// offline replay's of every event it was given, across unloads and reloads.

#include "integration/support.h"

namespace sculpt::integration {
namespace {

class IdleUnload : public ServerTest {
 protected:
  // Waits for the n-th "session unloaded" line of `id` (n counts from 1).
  bool wait_unloaded(const std::string& id, std::size_t n) {
    const auto deadline = Clock::now() + kWait;
    while (Clock::now() < deadline) {
      std::size_t seen = 0;
      for (const std::string& line : server_->log_lines()) {
        const auto f = parse_logfmt(line);
        if (f.count("msg") && f.at("msg") == "session unloaded" && f.count("session") &&
            f.at("session") == id)
          ++seen;
      }
      if (seen >= n) return true;
      std::this_thread::sleep_for(milliseconds(50));
    }
    return false;
  }

  ::testing::AssertionResult matches_replay(const std::string& id,
                                            const std::vector<v1::StrokeEvent>& events) {
    const v1::SessionInfo info = get_session(id);
    std::string error;
    const auto expected = replay_fingerprint("icosphere:2", events, server_->data_dir(), &error);
    if (!expected) return ::testing::AssertionFailure() << error;
    if (info.mesh_fingerprint() != *expected)
      return ::testing::AssertionFailure()
             << hex64(info.mesh_fingerprint()) << " != replay " << hex64(*expected);
    return ::testing::AssertionSuccess();
  }
};

TEST_F(IdleUnload, AnIdleSessionIsUnloadedListedAndReloadedBitIdentical) {
  auto args = default_args();
  args.insert(args.end(), {"--idle-unload", "0.5"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string id = create_session("icosphere:2", "idle").session_id();
  std::vector<v1::StrokeEvent> all;
  {
    Participant p(*client_, id, "ada", 1);
    ASSERT_TRUE(p.wait_ready());
    const auto events = stroke(test_brush(), arc_dabs(20, 0.2, 0.0, 2.0));
    ASSERT_TRUE(send_all(p, events));
    all.insert(all.end(), events.begin(), events.end());
  }  // ada leaves
  ASSERT_TRUE(wait_unloaded(id, 1)) << "not unloaded after ada left";

  // listed while unloaded, with what it had
  const auto listed = operator_->list_sessions();
  ASSERT_TRUE(listed.ok()) << describe(listed.status);
  ASSERT_EQ(listed.value.sessions_size(), 1);
  EXPECT_EQ(listed.value.sessions(0).session_id(), id);
  EXPECT_EQ(listed.value.sessions(0).seq(), all.size());
  EXPECT_GT(listed.value.sessions(0).faces(), 1280u);

  // GetSession brings it back as it was
  EXPECT_TRUE(matches_replay(id, all));
  EXPECT_TRUE(server_->wait_for_log({{"msg", "session reloaded"}, {"session", id}}, kWait));

  // idle again; a Join brings it back and sculpts on
  ASSERT_TRUE(wait_unloaded(id, 2));
  {
    Participant p(*client_, id, "bea", 1000, 0);
    ASSERT_TRUE(p.wait_ready()) << "Join of an unloaded session";
    EXPECT_EQ(p.joined->session().seq(), all.size());
    const auto events = stroke(test_brush(), arc_dabs(15, -0.3, 1.0, 3.0));
    ASSERT_TRUE(send_all(p, events));
    EXPECT_TRUE(p.errors.empty());
    all.insert(all.end(), events.begin(), events.end());
  }
  // a Watch and an Export bring it back too
  ASSERT_TRUE(wait_unloaded(id, 3));
  {
    v1::WatchRequest w;
    w.set_session_id(id);
    auto watch = client_->watch(w, test_stream_options());
    bool snapshot = false;
    const auto deadline = Clock::now() + kWait;
    while (!snapshot && Clock::now() < deadline)
      if (auto m = watch->next(milliseconds(100))) snapshot = m->has_snapshot();
    EXPECT_TRUE(snapshot) << "Watch of an unloaded session";
    watch->cancel();
  }
  ASSERT_TRUE(wait_unloaded(id, 4));
  const auto exported = client_->export_mesh(id, v1::UploadedMesh::FORMAT_PLY);
  ASSERT_TRUE(exported.ok()) << describe(exported.status);
  const PlyInfo ply = parse_ply(exported.value.data());
  ASSERT_TRUE(ply.ok) << ply.error;
  EXPECT_EQ(exported.value.seq(), all.size());
  EXPECT_TRUE(matches_replay(id, all));
}

TEST_F(IdleUnload, ASessionWithSomeoneInItStaysLoaded) {
  auto args = default_args();
  args.insert(args.end(), {"--idle-unload", "0.3"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string id = create_session("icosphere:2", "busy").session_id();
  Participant p(*client_, id, "ada", 1);
  ASSERT_TRUE(p.wait_ready());
  p.pump_for(milliseconds(1500));
  for (const std::string& line : server_->log_lines())
    EXPECT_EQ(line.find("msg=\"session unloaded\""), std::string::npos) << line;
  // the participant is still served
  ASSERT_TRUE(send_all(p, stroke(test_brush(), arc_dabs(5, 0.0, 0.0, 0.5))));
  EXPECT_TRUE(p.errors.empty());
}

}  // namespace
}  // namespace sculpt::integration
