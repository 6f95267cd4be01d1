// The outsider of issue 14, against the real binary: a plain client that knows only proto/
// and no key cannot list, watch, get, export, join or undo; a viewer key watches but cannot
// sculpt, undo or delete; a wrong key is refused; the editor key deletes; --open restores
// the behaviour before keys; one address cannot create a ninth session within the hour; no
// key reaches the log or /metrics; two participants of one name are told apart by id.
//
// Every case asserts the status code and its message, that the server still answers, and
// that a healthy session, stroked meanwhile by an honest participant, has the fingerprint the
// offline replay of its events gives.

#include <grpcpp/grpcpp.h>

#include <filesystem>
#include <set>

#include "integration/support.h"

namespace sculpt::integration {
namespace {

class HostileAccess : public ServerTest {
 protected:
  // A healthy session ("victim") stroked by an honest participant with its editor key.
  void start_victim() {
    victim_ = create_session("icosphere:3", "victim");
    honest_ = std::make_unique<Participant>(*client_, victim_.session_id(), "ada", 1);
    ASSERT_TRUE(honest_->wait_ready());
    ASSERT_TRUE(send_all(*honest_, stroke(test_brush(), arc_dabs(30, 0.2, 0.0, 1.5))));
  }

  // The server answers, and the victim is the offline replay of what the honest participant
  // sent, bit for bit.
  void expect_victim_intact() {
    ASSERT_TRUE(honest_);
    EXPECT_EQ(http_get(server_->http_port(), "/healthz").status, 200) << "the server is down";
    const v1::SessionInfo info = get_session(victim_.session_id());
    EXPECT_EQ(info.seq(), honest_->sent_events.size()) << "someone else's event was applied";
    std::string error;
    const auto expected =
        replay_fingerprint("icosphere:3", honest_->sent_events, server_->data_dir(), &error);
    ASSERT_TRUE(expected) << error;
    EXPECT_EQ(hex64(info.mesh_fingerprint()), hex64(*expected))
        << "the victim differs from the offline replay of its honest events";
  }

  // A client of the same server that knows no key and no token: the outsider.
  client::SessionClient outsider() const {
    return client::SessionClient::connect(server_->grpc_target());
  }

  // The status a Join with `client`'s credentials (and `hello_key`, if any) ends with before
  // anything is joined.
  static grpc::Status refused_join(client::SessionClient& client, const std::string& id,
                                   const std::string& hello_key = {}) {
    v1::Hello hello;
    hello.set_session_id(id);
    hello.set_display_name("ada");  // the honest participant's name: names are no identity
    hello.set_key(hello_key);
    auto stream = client.join(hello, test_stream_options());
    if (!stream->wait_ended(kWait)) return grpc::Status(grpc::StatusCode::OK, "still open");
    EXPECT_FALSE(stream->next(milliseconds(0)).has_value()) << "a refused Join got a message";
    return stream->status().value_or(grpc::Status::OK);
  }

  static grpc::Status watch_status(client::SessionClient& client, const std::string& id) {
    v1::WatchRequest request;
    request.set_session_id(id);
    auto stream = client.watch(request, test_stream_options());
    if (!stream->wait_ended(kWait)) return grpc::Status(grpc::StatusCode::OK, "still open");
    return stream->status().value_or(grpc::Status::OK);
  }

  v1::SessionInfo victim_;
  std::unique_ptr<Participant> honest_;
};

::testing::AssertionResult has_status(const grpc::Status& s, grpc::StatusCode code,
                                      const std::string& fragment) {
  if (s.error_code() == code && s.error_message().find(fragment) != std::string::npos)
    return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "want " << client::status_code_name(code) << " with \""
                                       << fragment << "\", got " << describe(s);
}

TEST_F(HostileAccess, AnOutsiderWithoutKeysCanDoNothing) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  ASSERT_NO_FATAL_FAILURE(start_victim());
  const std::string id = victim_.session_id();
  client::SessionClient plain = outsider();

  EXPECT_TRUE(has_status(plain.list_sessions().status, grpc::StatusCode::UNAUTHENTICATED,
                         "listing sessions needs the operator token"));
  EXPECT_TRUE(has_status(plain.get_session(id).status, grpc::StatusCode::UNAUTHENTICATED,
                         "needs its editor or viewer key"));
  EXPECT_TRUE(has_status(plain.export_mesh(id, v1::UploadedMesh::FORMAT_PLY).status,
                         grpc::StatusCode::UNAUTHENTICATED, "needs its editor or viewer key"));
  EXPECT_TRUE(has_status(watch_status(plain, id), grpc::StatusCode::UNAUTHENTICATED,
                         "needs its editor or viewer key"));
  // a Join, then the undo of the honest stroke: the Join never gets that far
  EXPECT_TRUE(has_status(refused_join(plain, id), grpc::StatusCode::UNAUTHENTICATED,
                         "session '" + id + "' needs its editor or viewer key"));
  EXPECT_TRUE(has_status(plain.delete_session(id).status, grpc::StatusCode::UNAUTHENTICATED,
                         "needs its editor key"));
  // over HTTP too: the JSON list is the operator's
  const HttpResponse listed = http_get(server_->http_port(), "/api/sessions");
  EXPECT_EQ(listed.status, 401) << listed.body;
  EXPECT_NE(listed.body.find("\"status\":\"UNAUTHENTICATED\""), std::string::npos) << listed.body;
  EXPECT_EQ(listed.body.find(id), std::string::npos) << "the list leaked the session";
  ASSERT_NO_FATAL_FAILURE(expect_victim_intact());
}

TEST_F(HostileAccess, AWrongKeyIsRefusedNamingTheKeyNeeded) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  ASSERT_NO_FATAL_FAILURE(start_victim());
  const std::string id = victim_.session_id();
  client::SessionClient guesser = outsider();
  guesser.set_key(id, "AAAAAAAAAAAAAAAAAAAAAAAA");
  EXPECT_TRUE(has_status(guesser.get_session(id).status, grpc::StatusCode::PERMISSION_DENIED,
                         "the key does not open session '" + id + "'"));
  EXPECT_TRUE(has_status(watch_status(guesser, id), grpc::StatusCode::PERMISSION_DENIED,
                         "the key does not open"));
  EXPECT_TRUE(has_status(refused_join(guesser, id), grpc::StatusCode::PERMISSION_DENIED,
                         "the key does not open"));
  // another session's editor key opens only that session
  client::SessionClient other = outsider();
  const auto mine = other.create_session("mine", "cube");
  ASSERT_TRUE(mine.ok()) << describe(mine.status);
  other.set_key(id, mine.value.editor_key());
  EXPECT_TRUE(has_status(other.export_mesh(id, v1::UploadedMesh::FORMAT_PLY).status,
                         grpc::StatusCode::PERMISSION_DENIED, "the key does not open"));
  // a wrong operator token lists nothing
  client::SessionClient fake_operator = outsider();
  fake_operator.set_operator_token("not-the-token");
  EXPECT_TRUE(has_status(fake_operator.list_sessions().status, grpc::StatusCode::PERMISSION_DENIED,
                         "needs the operator token"));
  ASSERT_NO_FATAL_FAILURE(expect_victim_intact());
}

// The viewer key watches, gets and exports; a Join with it is read-only: its events and its
// undo are refused (PERMISSION_DENIED, nothing applied), and it cannot delete.
TEST_F(HostileAccess, AViewerKeyCannotSculptUndoOrDelete) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  ASSERT_NO_FATAL_FAILURE(start_victim());
  const std::string id = victim_.session_id();
  client::SessionClient viewer = outsider();
  viewer.set_key(id, victim_.viewer_key());
  ASSERT_TRUE(viewer.get_session(id).ok());
  ASSERT_TRUE(viewer.export_mesh(id, v1::UploadedMesh::FORMAT_OBJ).ok());

  Participant watcher(viewer, id, "ada", 5000);
  ASSERT_TRUE(watcher.wait_ready());
  ASSERT_TRUE(watcher.joined);
  EXPECT_EQ(watcher.joined->participant_id(), 0u) << "a read-only join is a viewer";
  const std::uint64_t undo = watcher.send([] {
    v1::StrokeEvent e;
    e.mutable_undo();
    return e;
  }());
  const std::uint64_t begin = watcher.send(stroke(test_brush(), {}, /*end=*/false).at(0));
  ASSERT_TRUE(watcher.wait_answered(undo));
  ASSERT_TRUE(watcher.wait_answered(begin));
  for (const std::uint64_t n : {undo, begin}) {
    ASSERT_TRUE(watcher.errors.count(n)) << "event " << n << " was acknowledged";
    EXPECT_EQ(watcher.errors.at(n).code(), static_cast<int>(grpc::StatusCode::PERMISSION_DENIED));
    EXPECT_NE(watcher.errors.at(n).message().find("need a Join with the editor key"),
              std::string::npos)
        << watcher.errors.at(n).message();
  }
  EXPECT_TRUE(has_status(viewer.delete_session(id).status, grpc::StatusCode::PERMISSION_DENIED,
                         "the viewer key of session '" + id + "' only watches"));
  ASSERT_NO_FATAL_FAILURE(expect_victim_intact());
}

// DeleteSession with the editor key: the session's streams end with NOT_FOUND, every call
// about it is NOT_FOUND after, and a restart does not bring it back.
TEST_F(HostileAccess, TheEditorKeyDeletesAndTheSessionIsGone) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  ASSERT_NO_FATAL_FAILURE(start_victim());
  const v1::SessionInfo doomed = create_session("icosphere:2", "doomed");
  const std::string id = doomed.session_id();
  Participant sculptor(*client_, id, "bob", 7000);
  ASSERT_TRUE(sculptor.wait_ready());
  ASSERT_TRUE(send_all(sculptor, stroke(test_brush(), arc_dabs(5, 0.1, 0.0, 0.5))));

  const auto deleted = client_->delete_session(id);
  ASSERT_TRUE(deleted.ok()) << describe(deleted.status);
  ASSERT_TRUE(sculptor.stream().wait_ended(kWait)) << "the deleted session's stream goes on";
  EXPECT_TRUE(has_status(sculptor.stream().status().value(), grpc::StatusCode::NOT_FOUND,
                         "session " + id + " was deleted"));
  client_->set_key(id, doomed.editor_key());  // the key no longer opens anything
  EXPECT_TRUE(has_status(client_->get_session(id).status, grpc::StatusCode::NOT_FOUND, id));
  EXPECT_TRUE(has_status(client_->delete_session(id).status, grpc::StatusCode::NOT_FOUND, id));
  const auto listed = operator_->list_sessions();
  ASSERT_TRUE(listed.ok()) << describe(listed.status);
  ASSERT_EQ(listed.value.sessions_size(), 1) << "only the victim is left";
  EXPECT_EQ(listed.value.sessions(0).session_id(), victim_.session_id());
  ASSERT_NO_FATAL_FAILURE(expect_victim_intact());

  // the store forgot it too; the victim restores with its keys
  honest_.reset();
  std::string error;
  ASSERT_TRUE(server_->restart(&error)) << error;
  connect();
  EXPECT_TRUE(has_status(client_->get_session(id).status, grpc::StatusCode::NOT_FOUND, id));
  const auto victim = client_->get_session(victim_.session_id());
  ASSERT_TRUE(victim.ok()) << "the editor key opens the restored victim: "
                           << describe(victim.status);
  client::SessionClient plain = outsider();
  EXPECT_EQ(plain.get_session(victim_.session_id()).status.error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
}

// With --open the server behaves as before keys: no key, no token, and everything works; its
// start-up line says access=open.
TEST_F(HostileAccess, OpenRestoresTheBehaviourBeforeKeys) {
  ASSERT_NO_FATAL_FAILURE(start_server({"--open"}));
  EXPECT_TRUE(server_->wait_for_log({{"msg", "listening"}, {"access", "open"}}, kWait))
      << "the start-up line does not say access=open";
  ASSERT_NO_FATAL_FAILURE(start_victim());
  client::SessionClient plain = outsider();
  const auto listed = plain.list_sessions();
  ASSERT_TRUE(listed.ok()) << describe(listed.status);
  EXPECT_EQ(listed.value.sessions_size(), 1);
  EXPECT_EQ(http_get(server_->http_port(), "/api/sessions").status, 200);
  ASSERT_TRUE(plain.get_session(victim_.session_id()).ok());
  ASSERT_TRUE(plain.export_mesh(victim_.session_id(), v1::UploadedMesh::FORMAT_PLY).ok());
  Participant guest(plain, victim_.session_id(), "guest", 9000);
  ASSERT_TRUE(guest.wait_ready());
  EXPECT_NE(guest.joined->participant_id(), 0u) << "an open Join sculpts";
  ASSERT_NO_FATAL_FAILURE(expect_victim_intact());
}

TEST_F(HostileAccess, WithoutOpenTheStartUpLineSaysAccessKeys) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  EXPECT_TRUE(server_->wait_for_log({{"msg", "listening"}, {"access", "keys"}}, kWait));
}

// A session stored before keys existed (tests/data/store/v1.db) has no keys: only the
// operator opens it; any key, or none, is refused saying so.
TEST_F(HostileAccess, ASessionStoredBeforeKeysOpensToTheOperatorOnly) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  ASSERT_TRUE(server_->terminate().exited);
  namespace fs = std::filesystem;
  const fs::path db = fs::path(server_->data_dir()) / "sculpt.db";
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db.string() + suffix);
  fs::copy_file(fs::path(SCULPT_TEST_DATA_DIR) / "store" / "v1.db", db);
  std::string error;
  ASSERT_TRUE(server_->start(&error)) << error;
  connect();
  const std::string old_id = "YUgOshA5CEWNv5vx";  // tests/data/store/README.md
  ASSERT_NO_FATAL_FAILURE(start_victim());
  client::SessionClient plain = outsider();
  EXPECT_TRUE(has_status(plain.get_session(old_id).status, grpc::StatusCode::UNAUTHENTICATED,
                         "was stored before sessions had keys: only the operator token opens it"));
  plain.set_key(old_id, victim_.editor_key());
  EXPECT_TRUE(has_status(refused_join(plain, old_id), grpc::StatusCode::PERMISSION_DENIED,
                         "was stored before sessions had keys"));
  const auto info = operator_->get_session(old_id);
  ASSERT_TRUE(info.ok()) << describe(info.status);
  EXPECT_EQ(info.value.seq(), 18u);
  ASSERT_NO_FATAL_FAILURE(expect_victim_intact());
}

// 8 creations per address per hour, over gRPC and HTTP together; the 9th is refused with
// when to try again; the operator is exempt.
TEST_F(HostileAccess, TheNinthCreationFromOneAddressIsRefused) {
  ASSERT_NO_FATAL_FAILURE(start_server({"--max-creates-per-hour", "8"}));
  ASSERT_NO_FATAL_FAILURE(start_victim());  // the first
  client::SessionClient plain = outsider();
  for (int i = 2; i <= 5; ++i) ASSERT_TRUE(plain.create_session("g", "cube").ok()) << i;
  const std::string body = R"({"name":"h","base":{"primitive":"cube"}})";
  const std::vector<std::string> json = {"Content-Type: application/json"};
  for (int i = 6; i <= 8; ++i) {
    const HttpResponse r = http_request(server_->http_port(), "POST", "/api/sessions", body, json);
    ASSERT_EQ(r.status, 201) << i << ": " << r.body;
    EXPECT_NE(r.body.find("\"editor_key\":\""), std::string::npos) << r.body;
  }
  EXPECT_TRUE(has_status(plain.create_session("ninth", "cube").status,
                         grpc::StatusCode::RESOURCE_EXHAUSTED,
                         "this address created 8 sessions in the last hour, the limit; try "
                         "again in "));
  const HttpResponse ninth =
      http_request(server_->http_port(), "POST", "/api/sessions", body, json);
  EXPECT_EQ(ninth.status, 429) << ninth.body;
  EXPECT_NE(ninth.body.find("try again in"), std::string::npos) << ninth.body;
  const auto by_operator = operator_->create_session("ops", "cube");
  EXPECT_TRUE(by_operator.ok()) << "the operator is exempt: " << describe(by_operator.status);
  const auto listed = operator_->list_sessions();
  ASSERT_TRUE(listed.ok());
  EXPECT_EQ(listed.value.sessions_size(), 9) << "8 of the address, 1 of the operator";
  ASSERT_NO_FATAL_FAILURE(expect_victim_intact());
}

// Keys are secrets: after joins, watches and refusals of every kind, at debug level, neither
// key is in the server's log or its /metrics.
TEST_F(HostileAccess, KeysNeverReachTheLogOrTheMetrics) {
  ASSERT_NO_FATAL_FAILURE(start_server({"--log-level", "debug"}));
  ASSERT_NO_FATAL_FAILURE(start_victim());
  const std::string id = victim_.session_id();
  client::SessionClient viewer = outsider();
  viewer.set_key(id, victim_.viewer_key());
  EXPECT_EQ(watch_status(viewer, "no-such-session").error_code(), grpc::StatusCode::NOT_FOUND);
  Participant watcher(viewer, id, "watcher", 3000);
  ASSERT_TRUE(watcher.wait_ready());
  watcher.send(stroke(test_brush(), {}, false).at(0));  // refused: read-only
  ASSERT_TRUE(watcher.wait_all_answered());
  EXPECT_FALSE(viewer.delete_session(id).ok());
  client::SessionClient wrong = outsider();
  wrong.set_key(id, victim_.editor_key() + "x");
  EXPECT_FALSE(wrong.get_session(id).ok());
  ASSERT_NO_FATAL_FAILURE(expect_victim_intact());

  const std::string log = server_->log_text();
  const HttpResponse metrics = http_get(server_->http_port(), "/metrics");
  ASSERT_EQ(metrics.status, 200);
  ASSERT_NE(log.find(id), std::string::npos) << "the log names sessions by id";
  for (const std::string& key : {victim_.editor_key(), victim_.viewer_key()}) {
    ASSERT_FALSE(key.empty());
    EXPECT_EQ(log.find(key), std::string::npos) << "a key is in the server log";
    EXPECT_EQ(metrics.body.find(key), std::string::npos) << "a key is in /metrics";
  }
}

// Names are not identities: a second "ada" gets her own participant id in Joined, and
// Presence shows both, told apart by id.
TEST_F(HostileAccess, TwoParticipantsOfOneNameHaveTheirOwnIds) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  ASSERT_NO_FATAL_FAILURE(start_victim());
  Participant twin(*client_, victim_.session_id(), "ada", 4000);
  ASSERT_TRUE(twin.wait_ready());
  ASSERT_TRUE(honest_->joined && twin.joined);
  EXPECT_NE(honest_->joined->participant_id(), twin.joined->participant_id());
  EXPECT_NE(twin.joined->participant_id(), 0u);
  ASSERT_TRUE(
      twin.pump_until([&] { return twin.presence && twin.presence->participants_size() == 2; }));
  std::set<std::uint32_t> ids;
  for (const v1::Participant& p : twin.presence->participants()) {
    EXPECT_EQ(p.display_name(), "ada");
    ids.insert(p.participant_id());
  }
  EXPECT_EQ(ids, (std::set<std::uint32_t>{honest_->joined->participant_id(),
                                          twin.joined->participant_id()}));
  ASSERT_NO_FATAL_FAILURE(expect_victim_intact());
}

}  // namespace
}  // namespace sculpt::integration
