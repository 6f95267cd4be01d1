// Nothing acknowledged is lost: SIGKILL in the middle of a stroke stream, SIGTERM with open
// streams; after a restart on the same data directory the session is what the offline replay
// of the acknowledged events gives.

#include <csignal>
#include <functional>
#include <iostream>

#include "integration/support.h"

namespace sculpt::integration {
namespace {

class Durability : public ServerTest {};

// The first `n` sent events (one participant on a fresh session: event i has seq i + 1),
// then the StrokeEnd the recovery adds for a stroke left open.
std::vector<v1::StrokeEvent> prefix_with_end(const std::vector<v1::StrokeEvent>& sent,
                                             std::size_t n) {
  std::vector<v1::StrokeEvent> out(sent.begin(),
                                   sent.begin() + static_cast<long>(std::min(n, sent.size())));
  bool open = false;
  for (const v1::StrokeEvent& e : out) {
    if (e.has_begin()) open = true;
    if (e.has_end()) open = false;
  }
  if (open) out.push_back(client::make_end());
  return out;
}

TEST_F(Durability, KillDuringAStrokeKeepsEveryAckedEvent) {
  // note: checkpoints every 50 events, so recovery is a checkpoint plus the log after it
  auto args = default_args();
  args.insert(args.end(), {"--checkpoint-every", "50"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string base = "icosphere:3";
  const std::string id = create_session(base).session_id();
  Participant a(*client_, id, "ada", 1);
  ASSERT_TRUE(a.wait_ready());

  // one long stroke; up to 8 events in flight; kill as soon as 120 are acked
  std::vector<v1::StrokeEvent> events = stroke(test_brush(), arc_dabs(300, 0.2, 0.0, 6.0), false);
  std::size_t next = 0;
  while (a.acks.size() < 120) {
    ASSERT_TRUE(a.pump_until(
        [&] { return a.answered() + 8 > a.sent_client_seqs.size() || a.acks.size() >= 120; }));
    if (a.acks.size() >= 120) break;
    ASSERT_LT(next, events.size());
    ASSERT_NE(a.send(events[next++]), 0u);
  }
  const ExitStatus killed = server_->kill9();
  EXPECT_EQ(killed.signal, SIGKILL) << killed.describe();
  // anything already in this process's queue was acked before the kill too
  a.pump_until([] { return false; }, milliseconds(200));
  ASSERT_TRUE(a.errors.empty()) << a.errors.begin()->second.message();
  // acks of one participant on a fresh session: event i has seq i + 1
  for (std::size_t i = 0; i < a.sent_client_seqs.size(); ++i) {
    const auto it = a.acks.find(a.sent_client_seqs[i]);
    if (it != a.acks.end()) {
      EXPECT_EQ(it->second, i + 1) << "ack seq of event " << i;
    }
  }
  const std::uint64_t last_acked = a.max_ack_seq;
  const std::size_t sent = a.sent_client_seqs.size();
  std::cerr << "[ info ] killed with " << sent << " events sent, " << last_acked << " acked\n";

  std::string error;
  ASSERT_TRUE(server_->restart(&error)) << error;
  ASSERT_NO_FATAL_FAILURE(connect());
  const auto got = client_->get_session(id);
  ASSERT_TRUE(got.ok()) << "session lost in the crash: " << describe(got.status);
  const v1::SessionInfo info = got.value;
  // every acked event is there; at most what was sent, plus the StrokeEnd of the open stroke
  EXPECT_GE(info.seq(), last_acked) << "acknowledged events were lost";
  EXPECT_LE(info.seq(), sent + 1);
  if (info.seq() > last_acked + 1) {
    std::cerr << "[ info ] recovered seq " << info.seq() << " > last acked " << last_acked
              << " + 1: events logged whose acks were still in flight at the kill\n";
  }
  // the mesh is the replay of the first seq events, or of seq - 1 events plus the server's end
  const std::string work = server_->data_dir();
  const auto fp_all =
      replay_fingerprint(base, prefix_with_end(a.sent_events, info.seq()), work, &error, 50);
  ASSERT_TRUE(fp_all.has_value()) << error;
  std::optional<std::uint64_t> fp_end;
  if (info.seq() > 0) {
    fp_end =
        replay_fingerprint(base, prefix_with_end(a.sent_events, info.seq() - 1), work, &error, 50);
    ASSERT_TRUE(fp_end.has_value()) << error;
  }
  EXPECT_TRUE(info.mesh_fingerprint() == *fp_all || (fp_end && info.mesh_fingerprint() == *fp_end))
      << "recovered fingerprint " << hex64(info.mesh_fingerprint()) << " at seq " << info.seq()
      << "; replay of the first " << info.seq() << " events gives " << hex64(*fp_all)
      << (fp_end
              ? ", of " + std::to_string(info.seq() - 1) + " events + end gives " + hex64(*fp_end)
              : "");

  // the stroke left open was ended: a new one begins; a fresh joiner's snapshot matches
  Participant b(*client_, id, "ada-again", 100000);
  ASSERT_TRUE(b.wait_ready());
  EXPECT_EQ(b.replica().seq(), info.seq());
  EXPECT_EQ(hex64(b.replica().checksum()), hex64(info.mirror_checksum()));
  ASSERT_TRUE(send_all(b, stroke(test_brush(), arc_dabs(5, -0.5, 0.0, 1.0))));
  EXPECT_TRUE(b.errors.empty()) << "after recovery: " << b.errors.begin()->second.message();
  EXPECT_EQ(b.acks.begin()->second, info.seq() + 1) << "seq continues after recovery";
}

// The same with nothing in flight: every sent event acked, the stroke open, then SIGKILL; the
// live fingerprint before the kill is known, so a difference tells a recovery bug from a
// replay one. `strokes` are sent in order, the last left open.
void kill_after_every_ack(ServerTest& t, ServerProcess& server, client::SessionClient*& client,
                          const std::function<void()>& reconnect,
                          const std::vector<std::vector<v1::StrokeEvent>>& strokes,
                          std::uint64_t checkpoint_every = 0) {
  const std::string base = "icosphere:3";
  const auto created = client->create_session("kill", base);
  ASSERT_TRUE(created.ok()) << describe(created.status);
  const std::string id = created.value.session_id();
  std::vector<v1::StrokeEvent> sent;
  {
    Participant a(*client, id, "ada", 1);
    ASSERT_TRUE(a.wait_ready());
    for (const auto& s : strokes) ASSERT_TRUE(send_all(a, s));
    ASSERT_TRUE(a.errors.empty()) << a.errors.begin()->second.message();
    sent = a.sent_events;
    const auto live = client->get_session(id);
    ASSERT_TRUE(live.ok());
    ASSERT_EQ(live.value.seq(), sent.size());
    std::string error;
    // note: live, the stroke is still open (no checkpoint can follow it yet); a Draw's end
    // leaves the mesh as it is, so the replay with the end and no checkpoint matches
    const auto live_fp =
        replay_fingerprint(base, prefix_with_end(sent, sent.size()), server.data_dir(), &error);
    ASSERT_TRUE(live_fp.has_value()) << error;
    EXPECT_EQ(hex64(live.value.mesh_fingerprint()), hex64(*live_fp))
        << "the live session already differs from the replay of its events";
    // recovered, the server has ended the stroke, and checkpointed if that was due
    const auto fp = replay_fingerprint(base, prefix_with_end(sent, sent.size()), server.data_dir(),
                                       &error, checkpoint_every);
    ASSERT_TRUE(fp.has_value()) << error;

    server.kill9();
    ASSERT_TRUE(server.restart(&error)) << error;
    reconnect();
    const auto got = client->get_session(id);
    ASSERT_TRUE(got.ok()) << describe(got.status);
    EXPECT_TRUE(got.value.seq() == sent.size() || got.value.seq() == sent.size() + 1)
        << "seq " << got.value.seq() << " after the kill, " << sent.size() << " before";
    EXPECT_EQ(hex64(got.value.mesh_fingerprint()), hex64(*fp))
        << "recovered mesh differs from the replay of the acked events + end, which the live "
        << "session matched before the kill (" << hex64(live.value.mesh_fingerprint()) << ")";
    Participant b(*client, id, "after", 1000);
    ASSERT_TRUE(b.wait_ready());
    EXPECT_EQ(hex64(b.replica().checksum()), hex64(got.value.mirror_checksum()));
  }
  (void)t;
}

TEST_F(Durability, KillWithAStrokeOpenAfterEveryAckRestoresTheReplay) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  client::SessionClient* c = client_.get();
  kill_after_every_ack(*this, *server_, c,
                       [&] {
                         connect();
                         c = client_.get();
                       },
                       {stroke(test_brush(), arc_dabs(30, 0.4, 0.0, 2.0)),
                        stroke(test_brush(), arc_dabs(69, -0.2, 0.0, 4.0), false)});
}

// why: the open stroke runs past the checkpoint interval, so no checkpoint could be taken
// (not between strokes) and recovery replays the whole log from the base
TEST_F(Durability, KillPastTheCheckpointIntervalMidStrokeRestoresTheReplay) {
  auto args = default_args();
  args.insert(args.end(), {"--checkpoint-every", "50"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  client::SessionClient* c = client_.get();
  kill_after_every_ack(
      *this, *server_, c,
      [&] {
        connect();
        c = client_.get();
      },
      {stroke(test_brush(), arc_dabs(119, -0.2, 0.0, 4.0), false)}, 50);
}

// A checkpoint is only a faster way to the same mesh: with one every 10 events, the live
// session after several checkpoints still equals the replay of its events.
TEST_F(Durability, CheckpointsKeepTheMeshTheReplayGives) {
  auto args = default_args();
  args.insert(args.end(), {"--checkpoint-every", "10"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string base = "icosphere:3";
  const std::string id = create_session(base).session_id();
  Participant a(*client_, id, "ada", 1);
  ASSERT_TRUE(a.wait_ready());
  std::string error;
  for (int s = 0; s < 3; ++s) {
    SCOPED_TRACE("after stroke " + std::to_string(s + 1));
    ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(20, 0.3 * (s - 1), 0.0, 2.0))));
    // note: a checkpoint is taken between strokes; give the tick that takes it time to run
    const bool checkpointed =
        server_
            ->wait_for_log({{"msg", "checkpoint"}, {"seq", std::to_string(a.sent_events.size())}},
                           milliseconds(2000))
            .has_value();
    const v1::SessionInfo info = get_session(id);
    ASSERT_EQ(info.seq(), a.sent_events.size());
    const auto fp = replay_fingerprint(base, a.sent_events, server_->data_dir(), &error, 10);
    ASSERT_TRUE(fp.has_value()) << error;
    EXPECT_EQ(hex64(info.mesh_fingerprint()), hex64(*fp))
        << "live session differs from the replay of its events after a checkpoint";
    // the replica must hold the chunks as the session now encodes them (a checkpoint that
    // re-encodes chunks at the same seq has to send them)
    ASSERT_TRUE(a.wait_replica_seq(info.seq()));
    const std::uint64_t snapshots_before = a.snapshots;
    a.pump_until([&] { return a.replica().checksum() == get_session(id).mirror_checksum(); },
                 milliseconds(2000));
    EXPECT_EQ(hex64(a.replica().checksum()), hex64(get_session(id).mirror_checksum()))
        << "replica at seq " << a.replica().seq() << " never matched GetSession.mirror_checksum"
        << (checkpointed ? " after the checkpoint at this seq" : "");
    std::cerr << "[ info ] stroke " << s + 1 << ": checkpoint "
              << (checkpointed ? "taken" : "not seen") << ", snapshots received since "
              << a.snapshots - snapshots_before << "\n";
  }
  std::size_t checkpoints = 0;
  for (const std::string& line : server_->log_lines()) {
    if (parse_logfmt(line)["msg"] == "checkpoint") ++checkpoints;
  }
  EXPECT_GT(checkpoints, 0u) << "no checkpoint was taken (test setup)";
  for (const std::string& line : server_->log_lines())
    EXPECT_NE(parse_logfmt(line)["msg"], "deprecated flag") << line;
}

// --snapshot-every, the old name of --checkpoint-every, still sets the interval (a stroke
// of 22 events checkpoints at seq 22, and the replay with the same interval agrees), with a
// warning that names the new flag.
TEST_F(Durability, TheOldSnapshotEveryFlagStillSetsTheCheckpointInterval) {
  auto args = default_args();
  args.insert(args.end(), {"--snapshot-every", "10"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  EXPECT_TRUE(server_
                  ->wait_for_log({{"msg", "deprecated flag"},
                                  {"flag", "--snapshot-every"},
                                  {"use", "--checkpoint-every"}},
                                 milliseconds(2000))
                  .has_value())
      << "no deprecation warning for --snapshot-every";
  const std::string base = "icosphere:3";
  const std::string id = create_session(base).session_id();
  Participant a(*client_, id, "ada", 1);
  ASSERT_TRUE(a.wait_ready());
  ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(20, 0.3, 0.0, 2.0))));
  ASSERT_EQ(a.sent_events.size(), 22u);
  EXPECT_TRUE(
      server_->wait_for_log({{"msg", "checkpoint"}, {"seq", "22"}}, milliseconds(5000)).has_value())
      << "no checkpoint after 22 events with --snapshot-every 10";
  std::string error;
  const auto fp = replay_fingerprint(base, a.sent_events, server_->data_dir(), &error, 10);
  ASSERT_TRUE(fp.has_value()) << error;
  EXPECT_EQ(hex64(get_session(id).mesh_fingerprint()), hex64(*fp));
}

TEST_F(Durability, SigtermEndsStreamsUnavailableExitsZeroAndKeepsEverything) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string base = "icosphere:3";
  const std::string id = create_session(base).session_id();
  const std::string id2 = create_session("icosphere:2", "second").session_id();
  Participant a(*client_, id, "ada", 1);
  v1::WatchRequest wr;
  wr.set_session_id(id);
  auto viewer = client_->watch(wr, test_stream_options());
  ASSERT_TRUE(a.wait_ready());
  // a finished stroke and an open one
  ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(30, 0.4, 0.0, 2.0))));
  ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(30, -0.4, 0.0, 2.0), false)));
  ASSERT_TRUE(a.errors.empty());
  const std::uint64_t last_acked = a.max_ack_seq;
  ASSERT_EQ(last_acked, a.sent_events.size());

  const auto t_term = Clock::now();
  const ExitStatus st = server_->terminate(std::chrono::seconds(15));
  const double term_ms = std::chrono::duration<double, std::milli>(Clock::now() - t_term).count();
  std::cerr << "[ info ] SIGTERM to exit: " << term_ms << " ms\n";
  // note: measured ~5 s whenever a client still holds a connection (even an idle one): the
  // server's gRPC Shutdown deadline waits for client transports to close; 10 s is the bound
  EXPECT_LT(term_ms, 10000.0) << "SIGTERM to exit took long (open streams: one Join, one Watch)";
  EXPECT_TRUE(st.exited && st.code == 0) << "SIGTERM: " << st.describe();
  ASSERT_TRUE(a.stream().wait_ended(milliseconds(5000)));
  ASSERT_TRUE(viewer->wait_ended(milliseconds(5000)));
  const grpc::Status join_status = *a.stream().status();
  const grpc::Status watch_status = *viewer->status();
  EXPECT_EQ(join_status.error_code(), grpc::StatusCode::UNAVAILABLE) << describe(join_status);
  EXPECT_EQ(watch_status.error_code(), grpc::StatusCode::UNAVAILABLE) << describe(watch_status);
  std::cerr << "[ info ] after SIGTERM: Join " << describe(join_status) << ", Watch "
            << describe(watch_status) << "\n";

  std::string error;
  ASSERT_TRUE(server_->restart(&error)) << error;
  ASSERT_NO_FATAL_FAILURE(connect());
  const auto listed = operator_->list_sessions();
  ASSERT_TRUE(listed.ok()) << describe(listed.status);
  EXPECT_EQ(listed.value.sessions_size(), 2) << "both sessions survive the restart";
  const auto got = client_->get_session(id);
  ASSERT_TRUE(got.ok()) << describe(got.status);
  // every acked event, plus (optionally) the StrokeEnd the server appended for the open stroke
  EXPECT_TRUE(got.value.seq() == last_acked || got.value.seq() == last_acked + 1)
      << "seq " << got.value.seq() << " after restart, last acked " << last_acked;
  const auto fp = replay_fingerprint(base, prefix_with_end(a.sent_events, a.sent_events.size()),
                                     server_->data_dir(), &error);
  ASSERT_TRUE(fp.has_value()) << error;
  EXPECT_EQ(hex64(got.value.mesh_fingerprint()), hex64(*fp))
      << "the restarted session differs from the replay of the acked events";
  const auto second = client_->get_session(id2);
  ASSERT_TRUE(second.ok()) << describe(second.status);
  EXPECT_EQ(second.value.faces(), 320u);
  EXPECT_EQ(second.value.name(), "second");
}

}  // namespace
}  // namespace sculpt::integration
