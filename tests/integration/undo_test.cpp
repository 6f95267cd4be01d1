// Undo and redo per participant on a real server (docs/server.md, "Undo"): two and three
// gRPC participants, each undoing only their own strokes; a refusal names who changed the
// region and changes nothing; a reconnect with Joined.author keeps one's history; the log
// (with its undo and redo events and their authors) replays to the served mesh.

#include "integration/support.h"

namespace sculpt::integration {
namespace {

class Undo : public ServerTest {};

// Once the replica reached the session's seq it holds the session's chunks.
void expect_converged(Participant& p, const std::string& id, client::SessionClient& client) {
  const auto info = client.get_session(id);
  ASSERT_TRUE(info.ok()) << describe(info.status);
  ASSERT_TRUE(p.wait_replica_seq(info.value.seq()));
  EXPECT_EQ(hex64(p.replica().checksum()), hex64(info.value.mirror_checksum()))
      << p.joined->participant_id() << ": replica differs from the session after undo/redo";
}

// The answer to one undo or redo: empty when acknowledged, else the EventError.
std::optional<v1::EventError> answer(Participant& p, v1::StrokeEvent event) {
  const std::uint64_t cs = p.send(std::move(event));
  EXPECT_TRUE(p.wait_answered(cs));
  const auto it = p.errors.find(cs);
  if (it == p.errors.end()) return std::nullopt;
  return it->second;
}

// Far apart on the sphere: latitude 0.9 (north), -0.9 (south), 0 near longitude 3.
std::vector<v1::StrokeEvent> north() { return stroke(test_brush(), arc_dabs(10, 0.9, 0.0, 1.5)); }
std::vector<v1::StrokeEvent> south() { return stroke(test_brush(), arc_dabs(10, -0.9, 0.0, 1.5)); }
std::vector<v1::StrokeEvent> equator() { return stroke(test_brush(), arc_dabs(10, 0.0, 3.0, 3.6)); }
// Over north's arc.
std::vector<v1::StrokeEvent> over_north() {
  return stroke(test_brush(), arc_dabs(10, 0.85, 0.3, 1.2));
}

TEST_F(Undo, EachOfTwoParticipantsUndoesTheirOwnStroke) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const v1::SessionInfo created = create_session("icosphere:3");
  const std::string id = created.session_id();
  Participant ada(*client_, id, "ada", 1000);
  Participant bob(*client_, id, "bob", 2000);
  ASSERT_TRUE(ada.wait_ready());
  ASSERT_TRUE(bob.wait_ready());
  EXPECT_GE(ada.joined->author().size(), 16u) << "the server chose no undo identity";
  EXPECT_NE(ada.joined->author(), bob.joined->author());

  ASSERT_TRUE(send_all(ada, north()));
  const v1::SessionInfo after_a = get_session(id);
  ASSERT_TRUE(send_all(bob, south()));
  const v1::SessionInfo after_ab = get_session(id);
  ASSERT_GT(after_a.faces(), created.faces());
  ASSERT_GT(after_ab.faces(), after_a.faces());

  // ada's Ctrl+Z takes back her stroke, not bob's newer one
  ASSERT_FALSE(answer(ada, client::make_undo()).has_value());
  const v1::SessionInfo undone = get_session(id);
  EXPECT_NE(undone.mesh_fingerprint(), after_ab.mesh_fingerprint());
  EXPECT_NE(undone.mesh_fingerprint(), after_a.mesh_fingerprint()) << "bob's stroke was undone";
  EXPECT_EQ(undone.faces(), after_ab.faces() - (after_a.faces() - created.faces()))
      << "the faces left are not those of bob's stroke alone";
  ASSERT_NO_FATAL_FAILURE(expect_converged(ada, id, *client_));
  ASSERT_NO_FATAL_FAILURE(expect_converged(bob, id, *client_));
  const auto nothing = answer(ada, client::make_undo());
  ASSERT_TRUE(nothing.has_value()) << "ada has nothing left to undo";
  EXPECT_NE(nothing->message().find("nothing to undo"), std::string::npos) << nothing->message();

  // her redo brings back the mesh with both strokes, bit for bit
  ASSERT_FALSE(answer(ada, client::make_redo()).has_value());
  EXPECT_EQ(hex64(get_session(id).mesh_fingerprint()), hex64(after_ab.mesh_fingerprint()));
  // bob's undo takes back his, then ada's hers: the base's faces again
  ASSERT_FALSE(answer(bob, client::make_undo()).has_value());
  ASSERT_FALSE(answer(ada, client::make_undo()).has_value());
  EXPECT_EQ(get_session(id).faces(), created.faces()) << "both undone: the base's faces";
  ASSERT_NO_FATAL_FAILURE(expect_converged(ada, id, *client_));
  ASSERT_NO_FATAL_FAILURE(expect_converged(bob, id, *client_));
}

TEST_F(Undo, AnUndoOverSomeoneElsesLaterStrokeIsRefusedNamingThem) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session("icosphere:3").session_id();
  Participant ada(*client_, id, "ada", 1000);
  Participant bob(*client_, id, "bob", 2000);
  ASSERT_TRUE(ada.wait_ready());
  ASSERT_TRUE(bob.wait_ready());
  ASSERT_TRUE(send_all(ada, north()));
  ASSERT_TRUE(send_all(bob, over_north()));
  const v1::SessionInfo both = get_session(id);

  const auto refused = answer(ada, client::make_undo());
  ASSERT_TRUE(refused.has_value()) << "the undo over bob's stroke was applied";
  EXPECT_EQ(refused->code(), 9) << "FAILED_PRECONDITION";
  const std::string bob_named =
      "bob (participant " + std::to_string(bob.joined->participant_id()) + ")";
  EXPECT_NE(refused->message().find(bob_named), std::string::npos) << refused->message();
  const v1::SessionInfo after = get_session(id);
  EXPECT_EQ(after.mesh_fingerprint(), both.mesh_fingerprint()) << "a refused undo changed the mesh";
  EXPECT_EQ(after.seq(), both.seq()) << "a refused undo was logged";

  // bob takes his back; then ada's undo goes through
  ASSERT_FALSE(answer(bob, client::make_undo()).has_value());
  ASSERT_FALSE(answer(ada, client::make_undo()).has_value());
  ASSERT_NO_FATAL_FAILURE(expect_converged(ada, id, *client_));
}

TEST_F(Undo, ThreeParticipantsUndoInAnyOrderAndTheLogReplaysToTheSameMesh) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const v1::SessionInfo created = create_session("icosphere:3");
  const std::string id = created.session_id();
  Participant ada(*client_, id, "ada", 1000);
  Participant bob(*client_, id, "bob", 2000);
  Participant cy(*client_, id, "cy", 3000);
  for (Participant* p : {&ada, &bob, &cy}) ASSERT_TRUE(p->wait_ready());
  ASSERT_TRUE(send_all(ada, north()));
  ASSERT_TRUE(send_all(bob, south()));
  ASSERT_TRUE(send_all(cy, equator()));
  const v1::SessionInfo all = get_session(id);

  // the oldest, then the newest, then the middle one: each in place
  ASSERT_FALSE(answer(ada, client::make_undo()).has_value());
  ASSERT_FALSE(answer(cy, client::make_undo()).has_value());
  const v1::SessionInfo bob_only = get_session(id);
  ASSERT_FALSE(answer(bob, client::make_undo()).has_value());
  EXPECT_EQ(get_session(id).faces(), created.faces()) << "all undone: the base's faces";
  for (Participant* p : {&ada, &bob, &cy})
    ASSERT_NO_FATAL_FAILURE(expect_converged(*p, id, *client_));
  // redo in another order again
  ASSERT_FALSE(answer(bob, client::make_redo()).has_value());
  EXPECT_EQ(get_session(id).faces(), bob_only.faces());
  ASSERT_FALSE(answer(cy, client::make_redo()).has_value());
  ASSERT_FALSE(answer(ada, client::make_redo()).has_value());
  EXPECT_EQ(get_session(id).faces(), all.faces());

  // cy strokes over ada's region: ada's undo is refused naming cy, bob's is not affected
  ASSERT_TRUE(send_all(cy, over_north()));
  const auto refused = answer(ada, client::make_undo());
  ASSERT_TRUE(refused.has_value());
  EXPECT_NE(refused->message().find("cy (participant " +
                                    std::to_string(cy.joined->participant_id()) + ")"),
            std::string::npos)
      << refused->message();
  ASSERT_FALSE(answer(bob, client::make_undo()).has_value());
  const v1::SessionInfo served = get_session(id);
  for (Participant* p : {&ada, &bob, &cy})
    ASSERT_NO_FATAL_FAILURE(expect_converged(*p, id, *client_));

  // the log alone (undo and redo events with their authors) gives the served mesh
  const ProcessResult replay =
      run_process({server_binary(), "replay", "--store", server_->data_dir(), "--session", id});
  ASSERT_TRUE(replay.status.exited && replay.status.code == 0) << replay.err;
  EXPECT_NE(replay.out.find("\"fingerprint\":\"" + hex64(served.mesh_fingerprint()) + "\""),
            std::string::npos)
      << replay.out << " served " << hex64(served.mesh_fingerprint());
}

TEST_F(Undo, AReconnectWithItsAuthorKeepsItsHistory) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const v1::SessionInfo created = create_session("icosphere:3");
  const std::string id = created.session_id();
  std::string token;
  std::uint64_t seq = 0;
  {
    Participant ada(*client_, id, "ada", 1000);
    ASSERT_TRUE(ada.wait_ready());
    token = ada.joined->author();
    ASSERT_TRUE(send_all(ada, north()));
    seq = get_session(id).seq();
    ada.stream().cancel();
  }
  // someone else cannot undo her stroke
  Participant bob(*client_, id, "bob", 2000);
  ASSERT_TRUE(bob.wait_ready());
  const auto not_his = answer(bob, client::make_undo());
  ASSERT_TRUE(not_his.has_value());
  EXPECT_NE(not_his->message().find("nothing to undo"), std::string::npos) << not_his->message();

  // she comes back with her token and resumes: her stroke is still hers to undo
  v1::Hello hello;
  hello.set_session_id(id);
  hello.set_display_name("ada");
  hello.set_author(token);
  Participant back(*client_, hello, 3000);
  ASSERT_TRUE(back.wait_ready());
  EXPECT_EQ(back.joined->author(), token);
  ASSERT_FALSE(answer(back, client::make_undo()).has_value());
  EXPECT_EQ(get_session(id).faces(), created.faces());
  EXPECT_GT(get_session(id).seq(), seq);

  // a token too short to be unguessable is refused at the Hello
  hello.set_author("short");
  Participant bad(*client_, hello, 4000);
  EXPECT_FALSE(bad.wait_ready(milliseconds(5000)));
  EXPECT_EQ(bad.stream().finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

}  // namespace
}  // namespace sculpt::integration
