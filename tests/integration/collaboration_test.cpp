// Several participants on one session of a real server: interleaved strokes, late joiners
// and viewers, streams that end in the middle of a stroke (undo per participant:
// undo_test.cpp).

#include <set>

#include "integration/support.h"

namespace sculpt::integration {
namespace {

class Collaboration : public ServerTest {};

// Everything both replicas must agree on once they reached the session's seq.
void expect_converged(Participant& p, const std::string& session_id, client::SessionClient& client,
                      const char* who) {
  const auto info = client.get_session(session_id);
  ASSERT_TRUE(info.ok()) << describe(info.status);
  ASSERT_TRUE(p.wait_replica_seq(info.value.seq()))
      << who << ": replica stuck at seq " << p.replica().seq() << ", session at "
      << info.value.seq();
  EXPECT_EQ(p.replica().seq(), info.value.seq()) << who;
  EXPECT_EQ(hex64(p.replica().checksum()), hex64(info.value.mirror_checksum()))
      << who << ": replica checksum differs from GetSession.mirror_checksum at seq "
      << info.value.seq();
  EXPECT_EQ(p.replica().face_count(), info.value.faces())
      << who << ": the replica's chunks do not hold exactly the session's faces";
}

TEST_F(Collaboration, TwoClientsSculptOneSessionAtOnce) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const v1::SessionInfo created = create_session("icosphere:3");
  ASSERT_FALSE(created.session_id().empty());
  EXPECT_EQ(created.seq(), 0u);
  EXPECT_EQ(created.faces(), 1280u);
  const v1::SessionInfo at0 = get_session(created.session_id());

  Participant a(*client_, created.session_id(), "ada", 1000);
  Participant b(*client_, created.session_id(), "bob", 2000);
  ASSERT_TRUE(a.wait_ready()) << "ada got no Joined + snapshot";
  ASSERT_TRUE(b.wait_ready()) << "bob got no Joined + snapshot";
  // Joined first, then the snapshot of seq 0
  for (Participant* p : {&a, &b}) {
    ASSERT_GE(p->order.size(), 2u);
    EXPECT_EQ(p->order[0], v1::ServerMessage::kJoined);
    EXPECT_EQ(p->order[1], v1::ServerMessage::kSnapshot);
    EXPECT_EQ(p->replica().seq(), 0u);
    EXPECT_EQ(hex64(p->replica().checksum()), hex64(at0.mirror_checksum()));
    EXPECT_EQ(p->joined->session().session_id(), created.session_id());
  }
  EXPECT_NE(a.joined->participant_id(), 0u);
  EXPECT_NE(b.joined->participant_id(), 0u);
  EXPECT_NE(a.joined->participant_id(), b.joined->participant_id());
  // both see both in the presence
  for (Participant* p : {&a, &b}) {
    EXPECT_TRUE(p->pump_until([&] { return p->presence && p->presence->participants_size() == 2; }))
        << "presence never listed both participants";
  }
  if (a.presence && a.presence->participants_size() == 2) {
    std::set<std::string> names;
    for (const auto& q : a.presence->participants()) names.insert(q.display_name());
    EXPECT_EQ(names, (std::set<std::string>{"ada", "bob"}));
  }

  // interleaved strokes: both begin, then dabs alternate, then both end
  constexpr int kDabs = 60;
  const auto a_dabs = arc_dabs(kDabs, 0.5, 0.0, 2.0);
  const auto b_dabs = arc_dabs(kDabs, -0.5, 3.0, 5.0);
  std::vector<std::uint64_t> a_dab_seqs, b_dab_seqs;
  a.send(client::make_begin(test_brush(), 1));
  b.send(client::make_begin(test_brush(), 1));
  for (int i = 0; i < kDabs; ++i) {
    a_dab_seqs.push_back(a.send(a_dabs[static_cast<std::size_t>(i)]));
    b_dab_seqs.push_back(b.send(b_dabs[static_cast<std::size_t>(i)]));
    // keep a bounded window in flight, reading both streams meanwhile
    for (Participant* p : {&a, &b}) {
      ASSERT_TRUE(p->pump_until([&] { return p->answered() + 16 > p->sent_client_seqs.size(); }))
          << "no answers within " << kWait.count() << " ms";
    }
  }
  a.send(client::make_end());
  b.send(client::make_end());
  ASSERT_TRUE(a.wait_all_answered());
  ASSERT_TRUE(b.wait_all_answered());

  // every event acked, none refused, acks numbered in order
  for (Participant* p : {&a, &b}) {
    EXPECT_EQ(p->acks.size(), p->sent_client_seqs.size());
    for (const auto& [cs, e] : p->errors) {
      ADD_FAILURE() << "event " << cs << " refused: " << e.code() << " " << e.message();
    }
    EXPECT_TRUE(acks_strictly_increase(*p));
  }
  // session-wide numbers: distinct, exactly 1..N over both participants
  std::set<std::uint64_t> seqs;
  for (Participant* p : {&a, &b}) {
    for (const auto& [cs, seq] : p->acks) {
      EXPECT_TRUE(seqs.insert(seq).second) << "seq " << seq << " acked twice";
    }
  }
  const std::size_t total = a.sent_client_seqs.size() + b.sent_client_seqs.size();
  ASSERT_EQ(seqs.size(), total);
  EXPECT_EQ(*seqs.begin(), 1u);
  EXPECT_EQ(*seqs.rbegin(), total) << "ack seqs are not consecutive";

  const v1::SessionInfo after = get_session(created.session_id());
  EXPECT_EQ(after.seq(), total);
  EXPECT_EQ(after.participants(), 2u);
  EXPECT_GT(after.faces(), created.faces()) << "the strokes did not refine the mesh";
  ASSERT_NO_FATAL_FAILURE(expect_converged(a, created.session_id(), *client_, "ada"));
  ASSERT_NO_FATAL_FAILURE(expect_converged(b, created.session_id(), *client_, "bob"));
  EXPECT_GT(a.deltas, 0u);

  // each delta names only the recipient's own dabs, each dab exactly once
  for (auto [p, own, other] :
       {std::tuple{&a, &a_dab_seqs, &b_dab_seqs}, std::tuple{&b, &b_dab_seqs, &a_dab_seqs}}) {
    std::multiset<std::uint64_t> got(p->delta_dabs.begin(), p->delta_dabs.end());
    EXPECT_EQ(got, std::multiset<std::uint64_t>(own->begin(), own->end()))
        << "Delta.dabs must list each of the recipient's own dabs exactly once";
    for (const std::uint64_t d : *other) EXPECT_EQ(got.count(d), 0u) << "someone else's dab " << d;
  }
  EXPECT_TRUE(a.apply_errors.empty());
  EXPECT_TRUE(b.apply_errors.empty());
  EXPECT_TRUE(a.stream().finish().ok());
  EXPECT_TRUE(b.stream().finish().ok());
}

TEST_F(Collaboration, LateJoinerAndViewerGetASnapshotThenFollowLiveDeltas) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session("icosphere:3").session_id();
  Participant a(*client_, id, "ada", 1000);
  ASSERT_TRUE(a.wait_ready());
  ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(80, 0.2, 0.0, 3.0))));
  const v1::SessionInfo mid = get_session(id);
  ASSERT_EQ(mid.seq(), 82u);

  Participant late(*client_, id, "late", 5000);
  v1::WatchRequest wr;
  wr.set_session_id(id);
  auto viewer = client_->watch(wr, test_stream_options());
  ASSERT_TRUE(late.wait_ready());
  ASSERT_GE(late.order.size(), 2u);
  EXPECT_EQ(late.order[0], v1::ServerMessage::kJoined);
  EXPECT_EQ(late.order[1], v1::ServerMessage::kSnapshot)
      << "a joiner without resume gets a snapshot";
  EXPECT_EQ(late.joined->session().seq(), mid.seq());
  EXPECT_EQ(late.replica().seq(), mid.seq());
  EXPECT_EQ(hex64(late.replica().checksum()), hex64(mid.mirror_checksum()))
      << "snapshot checksum differs from GetSession.mirror_checksum at the same seq";
  EXPECT_EQ(late.replica().face_count(), mid.faces());

  // the viewer: Joined (participant 0), Snapshot, Presence
  client::Replica view_replica;
  std::vector<v1::ServerMessage::MessageCase> view_order;
  const auto pump_viewer = [&](std::uint64_t until_seq) {
    const auto deadline = Clock::now() + kWait;
    while (Clock::now() < deadline &&
           !(view_replica.has_snapshot() && view_replica.seq() >= until_seq)) {
      auto m = viewer->next(milliseconds(50));
      if (!m) {
        if (viewer->ended()) break;
        continue;
      }
      view_order.push_back(m->message_case());
      if (m->has_joined()) {
        EXPECT_EQ(m->joined().participant_id(), 0u);
      }
      std::string error;
      EXPECT_TRUE(view_replica.apply(*m, &error)) << "viewer: " << error;
    }
  };
  pump_viewer(mid.seq());
  ASSERT_GE(view_order.size(), 2u);
  EXPECT_EQ(view_order[0], v1::ServerMessage::kJoined);
  EXPECT_EQ(view_order[1], v1::ServerMessage::kSnapshot);
  EXPECT_EQ(hex64(view_replica.checksum()), hex64(mid.mirror_checksum()));

  // live: more strokes by ada; the late joiner and the viewer follow with deltas only
  ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(80, -0.4, 1.0, 4.0))));
  const v1::SessionInfo end = get_session(id);
  ASSERT_TRUE(late.wait_replica_seq(end.seq()));
  EXPECT_EQ(hex64(late.replica().checksum()), hex64(end.mirror_checksum()));
  EXPECT_EQ(late.snapshots, 1u) << "no re-grid expected: live changes come as deltas";
  EXPECT_GT(late.deltas, 0u);
  EXPECT_TRUE(late.delta_dabs.empty()) << "the late joiner sent no dabs";
  EXPECT_TRUE(late.presence.has_value());
  pump_viewer(end.seq());
  EXPECT_EQ(view_replica.seq(), end.seq());
  EXPECT_EQ(hex64(view_replica.checksum()), hex64(end.mirror_checksum()));
  EXPECT_NE(std::find(view_order.begin(), view_order.end(), v1::ServerMessage::kPresence),
            view_order.end())
      << "the viewer got no Presence";
  // a viewer is not a participant
  EXPECT_EQ(end.participants(), 2u);
  viewer->cancel();
  EXPECT_EQ(viewer->finish().error_code(), grpc::StatusCode::CANCELLED);
}

TEST_F(Collaboration, AStreamEndingMidStrokeHasItsStrokeEndedByTheServer) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session("icosphere:3").session_id();
  const std::uint64_t fp0 = get_session(id).mesh_fingerprint();
  Participant b(*client_, id, "bob", 2000);
  ASSERT_TRUE(b.wait_ready());
  std::uint64_t last_ack = 0;
  {
    Participant a(*client_, id, "ada", 1000);
    ASSERT_TRUE(a.wait_ready());
    ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(20, 0.0, 0.0, 1.0), /*end=*/false)));
    last_ack = a.max_ack_seq;
    EXPECT_TRUE(a.stream().finish().ok()) << describe(a.stream().finish());
  }
  // the server appends the StrokeEnd: seq moves by one, and the stroke is ada's undo step
  ASSERT_TRUE(b.pump_until([&] {
    const auto info = client_->get_session(id);
    return info.ok() && info.value.seq() == last_ack + 1;
  })) << "after ada left mid-stroke the session seq is "
      << get_session(id).seq() << ", expected last ack " << last_ack
      << " + 1 (the server's StrokeEnd)";
  EXPECT_EQ(get_session(id).participants(), 1u);
  // the ended stroke is ada's step: bob has nothing of his to undo (undo_test.cpp)
  const std::uint64_t fp1 = get_session(id).mesh_fingerprint();
  EXPECT_NE(fp1, fp0);
  ASSERT_TRUE(send_all(b, {client::make_undo()}));
  ASSERT_EQ(b.errors.size(), 1u);
  EXPECT_NE(b.errors.begin()->second.message().find("nothing to undo"), std::string::npos)
      << b.errors.begin()->second.message();
  EXPECT_EQ(hex64(get_session(id).mesh_fingerprint()), hex64(fp1));
  ASSERT_NO_FATAL_FAILURE(expect_converged(b, id, *client_, "bob"));
}

}  // namespace
}  // namespace sculpt::integration
