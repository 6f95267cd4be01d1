// The client library's Connection (client/lib/connection.h) and the sculpt-client CLI
// (client/cli/) against the real server: replicas that converge to GetSession's checksum,
// reconnection after a client-side drop (resumed with a Delta), after SIGKILL + restart and
// after a graceful restart (resumed, converged), and every CLI command with its exit codes.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <future>
#include <iostream>
#include <sstream>

#include "integration/support.h"
#include "lib/connection.h"
#include "support/ports.h"
#include "support/temp_dir.h"

namespace sculpt::integration {
namespace {

using test::TempDir;

// --- helpers --------------------------------------------------------------------------------

// The sculpt-client binary beside the server under test: <build>/server/sculpt-server ->
// <build>/client/sculpt-client (tests/CMakeLists.txt names only the server).
std::string client_binary() {
  const std::filesystem::path server = server_binary();
  return (server.parent_path().parent_path() / "client" / "sculpt-client").string();
}

std::string test_data(const std::string& relative) {
  return std::string(SCULPT_TEST_DATA_DIR) + "/" + relative;
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty()) out.push_back(line);
  return out;
}

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream b;
  b << in.rdbuf();
  return b.str();
}

// The value of `"key":` in a flat JSON object (a string's contents, or a bare token).
std::string json_field(const std::string& json, const std::string& key) {
  const std::string k = "\"" + key + "\"";
  std::size_t p = json.find(k);
  if (p == std::string::npos) return {};
  p = json.find(':', p + k.size());
  if (p == std::string::npos) return {};
  ++p;
  while (p < json.size() && json[p] == ' ') ++p;
  if (p < json.size() && json[p] == '"') {
    const std::size_t e = json.find('"', p + 1);
    return json.substr(p + 1, e - p - 1);
  }
  std::size_t e = p;
  while (e < json.size() && json[e] != ',' && json[e] != '}') ++e;
  return json.substr(p, e - p);
}

std::string show(const ProcessResult& r) {
  return r.status.describe() + "\n--- stdout ---\n" + r.out + "--- stderr ---\n" + r.err;
}

// Connection options for a test: bounded everywhere, quick reconnects.
client::ConnectionOptions connection_options(const std::string& target, const std::string& id,
                                             const std::string& name, const std::string& key = {}) {
  client::ConnectionOptions o;
  o.target = target;
  o.session_id = id;
  o.key = key;
  o.display_name = name;
  o.open_timeout = kWait;
  o.stream_deadline = kStreamDeadline;
  o.reconnect.initial_backoff = milliseconds(50);
  o.reconnect.max_backoff = milliseconds(500);
  o.reconnect.max_total = milliseconds(20000);
  o.reconnect.attempt_timeout = milliseconds(5000);
  return o;
}

// Sends every event, at most `window` unanswered; true when all were sent.
bool send_events(client::Connection& c, const std::vector<v1::StrokeEvent>& events,
                 std::uint64_t window = 8) {
  for (const v1::StrokeEvent& e : events) {
    if (!c.wait_until(
            [&](const client::ConnectionStats& s) {
              return s.events_sent < s.acks + s.errors + s.lost + window;
            },
            kWait))
      return false;
    if (!c.send(e).ok()) return false;
  }
  return c.wait_all_answered(kWait);
}

// Every outcome acked; the first that is not, described.
::testing::AssertionResult all_acked(const client::Connection& c) {
  for (const auto& [cs, o] : c.outcomes()) {
    if (o.kind != client::EventOutcome::kAcked) {
      return ::testing::AssertionFailure() << "client_seq " << cs << " is " << o.kind << ": "
                                           << o.error.code() << " " << o.error.message();
    }
  }
  return ::testing::AssertionSuccess();
}

// --- the Connection -------------------------------------------------------------------------

class Connection : public ServerTest {
 protected:
  // The replica at the session's seq with the session's checksum.
  void expect_converged(client::Connection& c, const std::string& id) {
    const v1::SessionInfo info = get_session(id);
    ASSERT_TRUE(c.wait_seq(info.seq(), kWait))
        << "replica at seq " << c.stats().seq << ", session at " << info.seq();
    const auto [seq, sum] =
        c.with_replica([](const client::Replica& m) { return std::pair(m.seq(), m.checksum()); });
    EXPECT_EQ(seq, info.seq());
    const client::ConnectionStats s = c.stats();
    std::string refusals;
    for (const std::string& e : c.replica_errors()) refusals += "\n  replica refused: " + e;
    EXPECT_EQ(hex64(sum), hex64(info.mirror_checksum()))
        << "the connection's replica differs from the session at seq " << info.seq() << " ("
        << s.snapshots << " snapshots, " << s.deltas << " deltas, " << s.reconnects
        << " reconnects: " << s.resumed_with_delta << " resumed with a delta, "
        << s.resumed_with_snapshot << " with a snapshot, " << s.resyncs << " resyncs)" << refusals;
  }
};

TEST_F(Connection, SculptsAndItsReplicaMatchesTheServer) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session().session_id();
  grpc::Status st;
  auto c = client::Connection::open(
      connection_options(server_->grpc_target(), id, "ada", client_->key(id)), &st);
  ASSERT_TRUE(c) << describe(st);
  EXPECT_EQ(c->state(), client::ConnectionState::kLive);
  EXPECT_NE(c->participant_id(), 0u);
  EXPECT_EQ(c->stats().snapshots, 1u);

  const auto events = stroke(test_brush(), arc_dabs(30, 0.3, 0.0, 2.0));
  ASSERT_TRUE(send_events(*c, events));
  EXPECT_TRUE(all_acked(*c));
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));
  // every dab was named by a delta: one latency each
  EXPECT_TRUE(c->wait_all_dabs_seen(kWait));
  EXPECT_EQ(c->dab_latencies_ms().size(), 30u);
  EXPECT_EQ(c->ack_latencies_ms().size(), events.size());
  for (const double ms : c->dab_latencies_ms()) EXPECT_GE(ms, 0.0);
  // a refused event is recorded by client_seq
  const client::SendResult bad = c->send(client::make_end());  // no stroke open
  ASSERT_TRUE(bad.ok()) << describe(bad.status);
  ASSERT_TRUE(c->wait_answered(bad.client_seq, kWait));
  const auto o = c->outcome(bad.client_seq);
  ASSERT_TRUE(o.has_value());
  EXPECT_EQ(o->kind, client::EventOutcome::kRefused);
  EXPECT_EQ(o->error.code(), static_cast<int>(grpc::StatusCode::FAILED_PRECONDITION));
  EXPECT_TRUE(c->replica_errors().empty());
  EXPECT_TRUE(c->close().ok()) << describe(c->final_status());
  EXPECT_EQ(c->state(), client::ConnectionState::kClosed);
  EXPECT_FALSE(c->send(client::make_undo()).ok()) << "a closed connection refuses events";
}

TEST_F(Connection, OpenReportsAnUnknownSessionAndAServerThatIsDown) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  grpc::Status st;
  auto c = client::Connection::open(
      connection_options(server_->grpc_target(), "no-such-session", "ada"), &st);
  EXPECT_FALSE(c);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND) << describe(st);

  const std::string nowhere = "127.0.0.1:" + std::to_string(test::free_loopback_port());
  const auto started = Clock::now();
  auto d = client::Connection::open(connection_options(nowhere, "x", "ada"), &st);
  EXPECT_FALSE(d);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAVAILABLE) << describe(st);
  EXPECT_LT(Clock::now() - started, std::chrono::seconds(5)) << "a refused connect fails fast";
}

// The server stays up; the client cancels its own stream (as a network drop would end it).
// The connection rejoins with resume_after_seq = its replica's seq and gets a Delta.
TEST_F(Connection, ClientSideDropResumesWithADeltaNotASnapshot) {
  auto args = default_args();
  args.insert(args.end(), {"--checkpoint-every", "1000000"});  // no checkpoint: a delta is possible
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string id = create_session().session_id();
  grpc::Status st;
  auto c = client::Connection::open(
      connection_options(server_->grpc_target(), id, "bob", client_->key(id)), &st);
  ASSERT_TRUE(c) << describe(st);
  Participant ada(*client_, id, "ada", 1000);
  ASSERT_TRUE(ada.wait_ready());

  // bob opens a stroke and drops in the middle of it
  ASSERT_TRUE(c->send(client::make_begin(test_brush())).ok());
  for (const auto& d : arc_dabs(10, -0.3, 0.0, 1.0)) ASSERT_TRUE(c->send(d).ok());
  ASSERT_TRUE(c->wait_all_answered(kWait));
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));
  const std::uint64_t dropped_at_seq = c->stats().seq;
  ASSERT_TRUE(c->simulate_drop());
  // ada sculpts while bob is away and after
  ASSERT_TRUE(send_all(ada, stroke(test_brush(), arc_dabs(30, 0.3, 0.0, 2.0))));
  ASSERT_TRUE(
      c->wait_until([](const client::ConnectionStats& s) { return s.reconnects >= 1; }, kWait))
      << "state " << client::connection_state_name(c->state()) << ", last drop "
      << describe(c->last_drop_status());
  ASSERT_TRUE(c->wait_live(kWait));
  const client::ConnectionStats s = c->stats();
  EXPECT_EQ(s.drops, 1u);
  EXPECT_EQ(s.reconnects, 1u);
  EXPECT_EQ(s.resumed_with_delta, 1u) << "resume_after_seq " << dropped_at_seq
                                      << " with no checkpoint or re-grid since: expected a Delta";
  EXPECT_EQ(s.resumed_with_snapshot, 0u);
  EXPECT_EQ(s.snapshots, 1u) << "only the first join got a snapshot";
  EXPECT_EQ(s.resyncs, 0u);
  EXPECT_EQ(s.resume_mismatches, 0u);
  EXPECT_EQ(s.resumes_verified + s.resumes_unverified, 1u);
  EXPECT_EQ(s.lost, 0u) << "every event was answered before the drop";
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));

  // the server ended bob's open stroke: a dab is refused locally until a new begin
  const client::SendResult dab = c->send(arc_dabs(1, -0.3, 1.0, 1.0)[0]);
  EXPECT_EQ(dab.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << describe(dab.status);
  EXPECT_EQ(dab.client_seq, 0u);
  ASSERT_TRUE(send_events(*c, stroke(test_brush(), arc_dabs(10, -0.3, 1.0, 2.0))));
  EXPECT_TRUE(all_acked(*c));
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));
  EXPECT_TRUE(c->replica_errors().empty());
  EXPECT_TRUE(c->close().ok());
}

// SIGKILL, then the server comes back on the same port and data directory: the connection
// reconnects by itself and its replica converges to the restored session.
TEST_F(Connection, ServerKilledAndRestartedReconnectsAndConverges) {
  const int port = test::free_loopback_port();
  ASSERT_GT(port, 0);
  auto args = default_args();
  args.insert(args.end(), {"--grpc-port", std::to_string(port)});  // the last --grpc-port wins
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string id = create_session().session_id();
  grpc::Status st;
  auto c = client::Connection::open(
      connection_options(server_->grpc_target(), id, "ada", client_->key(id)), &st);
  ASSERT_TRUE(c) << describe(st);
  ASSERT_TRUE(send_events(*c, stroke(test_brush(), arc_dabs(30, 0.3, 0.0, 2.0))));
  EXPECT_TRUE(all_acked(*c));
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));
  const std::uint64_t seq_before = c->stats().seq;

  server_->kill9();
  ASSERT_TRUE(c->wait_until([](const client::ConnectionStats& s) { return s.drops >= 1; }, kWait));
  // while the server is down, events are refused at once (nothing queued)
  const client::SendResult refused = c->send(client::make_begin(test_brush()));
  EXPECT_EQ(refused.status.error_code(), grpc::StatusCode::UNAVAILABLE) << describe(refused.status);

  std::string error;
  ASSERT_TRUE(server_->restart(&error)) << error;
  ASSERT_EQ(server_->grpc_port(), port);
  ASSERT_NO_FATAL_FAILURE(connect());
  ASSERT_TRUE(
      c->wait_until([](const client::ConnectionStats& s) { return s.reconnects >= 1; }, kWait))
      << "state " << client::connection_state_name(c->state()) << ", last drop "
      << describe(c->last_drop_status()) << ", final " << describe(c->final_status());
  ASSERT_TRUE(c->wait_live(kWait));
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));
  EXPECT_EQ(get_session(id).seq(), seq_before) << "every acked event survives the kill";

  // and it keeps following: sculpt after the restart
  ASSERT_TRUE(send_events(*c, stroke(test_brush(), arc_dabs(20, -0.3, 0.0, 2.0))));
  EXPECT_TRUE(all_acked(*c));
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));
  const client::ConnectionStats s = c->stats();
  std::cerr << "[ info ] resume after SIGKILL + restart (resume_after_seq " << seq_before
            << "): " << s.resumed_with_delta << " delta, " << s.resumed_with_snapshot
            << " snapshot, " << s.resyncs << " resyncs, " << s.resume_mismatches
            << " resume mismatches\n";
  for (const std::string& e : c->replica_errors()) std::cerr << "[ info ] replica: " << e << "\n";
  EXPECT_EQ(s.reconnects, 1u);
  EXPECT_EQ(s.resyncs, 0u) << "a later delta did not fit the replica";
  // note: the server answers resume_after_seq == the restored seq with an empty Delta, but
  // the restored session re-made its grid from the current mesh and renumbered chunk
  // versions from 1: the old replica is not the session's replica. The connection detects it
  // (verify_resume) and resyncs; the server should answer a Snapshot (docs/client.md).
  EXPECT_EQ(s.resume_mismatches, 0u)
      << "SERVER: a resume at the restart seq was answered by a Delta the replica cannot follow: "
      << (c->replica_errors().empty() ? "" : c->replica_errors()[0]);
  c->close();
}

// SIGKILL in the middle of a stroke: the events without an answer are marked lost, every
// acked one survives, the open stroke is interrupted, and the replica converges.
TEST_F(Connection, KillDuringAStrokeMarksUnansweredEventsLostAndConverges) {
  const int port = test::free_loopback_port();
  ASSERT_GT(port, 0);
  auto args = default_args();
  args.insert(args.end(), {"--grpc-port", std::to_string(port)});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string id = create_session().session_id();
  grpc::Status st;
  auto c = client::Connection::open(
      connection_options(server_->grpc_target(), id, "ada", client_->key(id)), &st);
  ASSERT_TRUE(c) << describe(st);
  ASSERT_TRUE(c->send(client::make_begin(test_brush())).ok());
  // a dab every 2 ms (faster than the ticks answer them); kill once 40 events are acked
  bool killed = false;
  for (const auto& d : arc_dabs(2000, 0.2, 0.0, 6.0)) {
    ASSERT_TRUE(c->send(d).ok());
    if (c->stats().acks >= 40) {  // note: right after a send, so that one is in flight
      server_->kill9();
      killed = true;
      break;
    }
    std::this_thread::sleep_for(milliseconds(2));
  }
  ASSERT_TRUE(killed) << "40 acks did not come";
  ASSERT_TRUE(c->wait_until([](const client::ConnectionStats& s) { return s.drops >= 1; }, kWait));
  std::string error;
  ASSERT_TRUE(server_->restart(&error)) << error;
  ASSERT_NO_FATAL_FAILURE(connect());
  ASSERT_TRUE(
      c->wait_until([](const client::ConnectionStats& s) { return s.reconnects >= 1; }, kWait))
      << "final " << describe(c->final_status());
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));

  const client::ConnectionStats s = c->stats();
  std::uint64_t max_acked = 0;
  for (const auto& [cs, o] : c->outcomes()) {
    EXPECT_NE(o.kind, client::EventOutcome::kPending) << "client_seq " << cs;
    EXPECT_NE(o.kind, client::EventOutcome::kRefused)
        << "client_seq " << cs << ": " << o.error.message();
    if (o.kind == client::EventOutcome::kAcked) max_acked = std::max(max_acked, o.seq);
  }
  // note: an answer already on the wire may still arrive after the kill, so a lost event is
  // likely but not certain
  if (s.lost == 0) std::cerr << "[ info ] every event was answered before the kill\n";
  EXPECT_EQ(s.acks + s.lost, s.events_sent);
  EXPECT_GE(get_session(id).seq(), max_acked) << "an acked event was lost";
  EXPECT_TRUE(c->wait_all_dabs_seen(milliseconds(0))) << "lost dabs do not wait for a delta";
  std::cerr << "[ info ] kill during a stroke: " << s.acks << " acked, " << s.lost << " lost, "
            << "resumed with " << s.resumed_with_delta << " delta / " << s.resumed_with_snapshot
            << " snapshot, " << s.resume_mismatches << " resume mismatches, " << s.resyncs
            << " resyncs\n";
  const client::SendResult dab = c->send(arc_dabs(1, 0.2, 0.0, 0.0)[0]);
  EXPECT_EQ(dab.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << describe(dab.status);
  ASSERT_TRUE(send_events(*c, stroke(test_brush(), arc_dabs(10, -0.3, 0.0, 1.0))));
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));
  c->close();
}

// SIGTERM: the server ends every stream with UNAVAILABLE ("server shutting down"); a
// restart later, the connection is back and converged.
TEST_F(Connection, GracefulRestartReconnectsAndConverges) {
  const int port = test::free_loopback_port();
  ASSERT_GT(port, 0);
  auto args = default_args();
  args.insert(args.end(), {"--grpc-port", std::to_string(port)});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string id = create_session().session_id();
  grpc::Status st;
  auto c = client::Connection::open(
      connection_options(server_->grpc_target(), id, "ada", client_->key(id)), &st);
  ASSERT_TRUE(c) << describe(st);
  ASSERT_TRUE(send_events(*c, stroke(test_brush(), arc_dabs(20, 0.3, 0.0, 2.0))));
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));

  const ExitStatus exited = server_->terminate(std::chrono::seconds(15));
  EXPECT_TRUE(exited.exited && exited.code == 0) << exited.describe();
  ASSERT_TRUE(c->wait_until([](const client::ConnectionStats& s) { return s.drops >= 1; }, kWait));
  EXPECT_EQ(c->last_drop_status().error_code(), grpc::StatusCode::UNAVAILABLE)
      << describe(c->last_drop_status());
  std::string error;
  ASSERT_TRUE(server_->start(&error)) << error;
  ASSERT_NO_FATAL_FAILURE(connect());
  ASSERT_TRUE(
      c->wait_until([](const client::ConnectionStats& s) { return s.reconnects >= 1; }, kWait))
      << "final " << describe(c->final_status());
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));
  ASSERT_TRUE(send_events(*c, stroke(test_brush(), arc_dabs(20, -0.3, 0.0, 2.0))));
  EXPECT_TRUE(all_acked(*c));
  ASSERT_NO_FATAL_FAILURE(expect_converged(*c, id));
  const client::ConnectionStats s = c->stats();
  std::cerr << "[ info ] resume after a graceful restart: " << s.resumed_with_delta << " delta, "
            << s.resumed_with_snapshot << " snapshot, " << s.resyncs << " resyncs, "
            << s.resume_mismatches << " resume mismatches\n";
  for (const std::string& e : c->replica_errors()) std::cerr << "[ info ] replica: " << e << "\n";
  EXPECT_EQ(s.reconnects, 1u);
  EXPECT_EQ(s.resyncs, 0u) << "a later delta did not fit the replica";
  EXPECT_EQ(s.resume_mismatches, 0u)
      << "SERVER: a resume at the restart seq was answered by a Delta the replica cannot follow: "
      << (c->replica_errors().empty() ? "" : c->replica_errors()[0]);
  c->close();
}

// A server that never comes back: the reconnect gives up within its bounds.
TEST_F(Connection, ReconnectGivesUpWithinItsBounds) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session().session_id();
  auto o = connection_options(server_->grpc_target(), id, "ada", client_->key(id));
  o.reconnect.max_total = milliseconds(1500);
  grpc::Status st;
  auto c = client::Connection::open(o, &st);
  ASSERT_TRUE(c) << describe(st);
  const auto killed_at = Clock::now();
  server_->kill9();
  const auto deadline = Clock::now() + kWait;
  while (c->state() != client::ConnectionState::kFailed && Clock::now() < deadline)
    std::this_thread::sleep_for(milliseconds(20));
  EXPECT_EQ(c->state(), client::ConnectionState::kFailed);
  EXPECT_LT(Clock::now() - killed_at, std::chrono::seconds(8));
  EXPECT_EQ(c->final_status().error_code(), grpc::StatusCode::UNAVAILABLE)
      << describe(c->final_status());
  EXPECT_NE(c->final_status().error_message().find("gave up"), std::string::npos)
      << describe(c->final_status());
  EXPECT_GE(c->stats().reconnect_attempts, 2u);
  c->close();
}

// --- the CLI --------------------------------------------------------------------------------

class ClientCli : public ServerTest {
 protected:
  void SetUp() override {
    ASSERT_TRUE(std::filesystem::exists(client_binary()))
        << client_binary() << " is missing: build the sculpt-client target";
  }
  // Runs sculpt-client with `args`; when args[1] names a session whose key client_ knows, the
  // key goes first (`--key KEY`), as a user passes the key their link gave them.
  ProcessResult cli(std::vector<std::string> args, const std::string& target = "") {
    std::vector<std::string> argv = {client_binary(), "--server",
                                     target.empty() ? server_->grpc_target() : target};
    if (client_ && args.size() >= 2 && !client_->key(args[1]).empty())
      argv.insert(argv.end(), {"--key", client_->key(args[1])});
    argv.insert(argv.end(), args.begin(), args.end());
    return run_process(argv, std::chrono::seconds(45));
  }
  static bool exited_with(const ProcessResult& r, int code) {
    return r.status.exited && r.status.code == code;
  }
  // create's one line, "ID EDITOR_KEY VIEWER_KEY": the id, with its editor key now known to
  // client_; empty when the line is not that.
  std::string created_id(const ProcessResult& r) {
    std::istringstream line(r.out);
    std::string id, editor, viewer, more;
    if (!(line >> id >> editor >> viewer) || (line >> more)) return {};
    client_->set_key(id, editor);
    return id;
  }
};

TEST_F(ClientCli, CreateListInfoExportRoundTrip) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  TempDir tmp;
  const ProcessResult created = cli({"create", "round trip", "--primitive", "icosphere:3"});
  ASSERT_TRUE(exited_with(created, 0)) << show(created);
  ASSERT_EQ(lines_of(created.out).size(), 1u) << show(created);
  const std::string id = created_id(created);
  ASSERT_FALSE(id.empty()) << "create prints the id and its two keys: " << show(created);
  EXPECT_EQ(get_session(id).faces(), 1280u);

  const ProcessResult refused = cli({"list"});
  EXPECT_TRUE(exited_with(refused, 1)) << show(refused);
  EXPECT_NE(refused.err.find("UNAUTHENTICATED"), std::string::npos) << show(refused);
  const ProcessResult listed = cli({"--admin-token-file", secrets_.file("admin-token"), "list"});
  ASSERT_TRUE(exited_with(listed, 0)) << show(listed);
  EXPECT_NE(listed.out.find(id), std::string::npos) << show(listed);
  EXPECT_NE(listed.out.find("round trip"), std::string::npos) << show(listed);

  const ProcessResult info = cli({"info", id});
  ASSERT_TRUE(exited_with(info, 0)) << show(info);
  const v1::SessionInfo si = get_session(id);
  EXPECT_NE(info.out.find("faces         1280"), std::string::npos) << show(info);
  EXPECT_NE(info.out.find("fingerprint   " + hex64(si.mesh_fingerprint())), std::string::npos)
      << show(info);
  EXPECT_NE(info.out.find("checksum      " + hex64(si.mirror_checksum())), std::string::npos)
      << show(info);
  const ProcessResult info_json = cli({"info", id, "--json"});
  ASSERT_TRUE(exited_with(info_json, 0)) << show(info_json);
  EXPECT_EQ(json_field(info_json.out, "faces"), "1280") << show(info_json);

  // export in every format
  const std::string ply = tmp.file("mesh.ply"), obj = tmp.file("mesh.obj"),
                    drc = tmp.file("mesh.drc");
  for (const auto& [format, path] : {std::pair{"ply", ply}, {"obj", obj}, {"draco", drc}}) {
    const ProcessResult r = cli({"export", id, "--format", format, "--out", path});
    ASSERT_TRUE(exited_with(r, 0)) << format << ": " << show(r);
  }
  const PlyInfo parsed = parse_ply(read_all(ply));
  ASSERT_TRUE(parsed.ok) << parsed.error;
  EXPECT_EQ(parsed.faces, si.faces());
  EXPECT_EQ(parsed.non_triangles, 0u);
  EXPECT_EQ(obj_face_count(read_all(obj)), si.faces());
  EXPECT_GT(read_all(drc).size(), 0u);

  // the exported files are bases of new sessions
  for (const std::string& path : {ply, obj, drc}) {
    const ProcessResult r = cli({"create", "from " + path, "--mesh", path});
    ASSERT_TRUE(exited_with(r, 0)) << path << ": " << show(r);
    EXPECT_EQ(get_session(created_id(r)).faces(), si.faces()) << path;
  }

  // delete: the editor key does it; the session is gone after
  const ProcessResult deleted = cli({"delete", id});
  ASSERT_TRUE(exited_with(deleted, 0)) << show(deleted);
  const ProcessResult gone = cli({"info", id});
  EXPECT_TRUE(exited_with(gone, 1)) << show(gone);
  EXPECT_NE(gone.err.find("NOT_FOUND"), std::string::npos) << show(gone);
}

// The stroke file streamed through the service ends as the offline runner's mesh.
TEST_F(ClientCli, ReplayConvergesAndMatchesTheOfflineRunner) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session("icosphere:3").session_id();
  const std::string strokes = test_data("standard.jsonl");
  const ProcessResult r = cli({"replay", id, "--strokes", strokes, "--rate", "2000", "--json"});
  ASSERT_TRUE(exited_with(r, 0)) << show(r);
  EXPECT_EQ(json_field(r.out, "match"), "true") << show(r);
  EXPECT_EQ(json_field(r.out, "refused"), "0") << show(r);
  EXPECT_EQ(json_field(r.out, "acked"), json_field(r.out, "events")) << show(r);
  EXPECT_EQ(json_field(r.out, "resyncs"), "0") << show(r);

  const ProcessResult offline =
      run_process({server_binary(), "replay", "--base", "icosphere:3", "--strokes", strokes},
                  std::chrono::seconds(60));
  ASSERT_TRUE(offline.status.exited && offline.status.code == 0) << show(offline);
  const std::string fingerprint = json_field(offline.out, "fingerprint");
  ASSERT_EQ(fingerprint.size(), 16u) << offline.out;
  const v1::SessionInfo info = get_session(id);
  EXPECT_EQ(hex64(info.mesh_fingerprint()), fingerprint)
      << "the session differs from `sculpt-server replay` of the same file";
  EXPECT_EQ(json_field(r.out, "mesh_fingerprint"), fingerprint);
  EXPECT_EQ(json_field(r.out, "server_checksum"), hex64(info.mirror_checksum()));

  // a second run is another participant (its own undo identity): the first run's stroke is
  // not its to undo (docs/server.md, "Undo"), and the refusals change nothing
  TempDir tmp;
  std::ofstream(tmp.file("undo_redo.jsonl")) << "# undo then redo the standard stroke\n"
                                                "{\"undo\":{}}\n\n{\"redo\":{}}\n";
  const ProcessResult again = cli({"replay", id, "--strokes", tmp.file("undo_redo.jsonl")});
  EXPECT_NE(again.err.find("nothing to undo"), std::string::npos) << show(again);
  EXPECT_EQ(hex64(get_session(id).mesh_fingerprint()), fingerprint) << "a refusal changed it";
}

TEST_F(ClientCli, ReplayWithARefusedEventExitsOneNamingTheLine) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session("icosphere:3").session_id();
  TempDir tmp;
  const std::string path = tmp.file("outside.jsonl");
  std::ofstream(path) << "# a dab with no stroke begun\n"
                         "{\"dab\":{\"point\":{\"position\":{\"z\":1},\"normal\":{\"z\":1}}}}\n";
  const ProcessResult r = cli({"replay", id, "--strokes", path, "--rate", "0"});
  EXPECT_TRUE(exited_with(r, 1)) << show(r);
  EXPECT_NE(r.err.find(path + ":2: refused: FAILED_PRECONDITION"), std::string::npos) << show(r);
  EXPECT_NE(r.out.find(": match"), std::string::npos) << "the replica still matches: " << show(r);
}

TEST_F(ClientCli, ServerDownExitsThreeNamingTheAddress) {
  const std::string nowhere = "127.0.0.1:" + std::to_string(test::free_loopback_port());
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"list"},
        {"info", "abc"},
        {"create", "x", "--primitive", "cube"},
        {"export", "abc", "--format", "ply", "--out", "/dev/null"},
        {"replay", "abc", "--strokes", test_data("standard.jsonl")},
        {"watch", "abc", "--seconds", "1"}}) {
    const ProcessResult r = cli(args, nowhere);
    EXPECT_TRUE(exited_with(r, 3)) << args[0] << ": " << show(r);
    EXPECT_NE(r.err.find("cannot reach the server at " + nowhere), std::string::npos)
        << args[0] << ": " << show(r);
    EXPECT_NE(r.err.find("UNAVAILABLE"), std::string::npos) << args[0] << ": " << show(r);
  }
}

TEST_F(ClientCli, UnknownSessionIsNotFoundAndExitsOne) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  TempDir tmp;
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"info", "nope"},
        {"export", "nope", "--format", "obj", "--out", tmp.file("x.obj")},
        {"replay", "nope", "--strokes", test_data("standard.jsonl")},
        {"watch", "nope", "--seconds", "1"}}) {
    const ProcessResult r = cli(args);
    EXPECT_TRUE(exited_with(r, 1)) << args[0] << ": " << show(r);
    EXPECT_NE(r.err.find("NOT_FOUND"), std::string::npos) << args[0] << ": " << show(r);
    EXPECT_NE(r.err.find("'nope'"), std::string::npos) << args[0] << ": " << show(r);
  }
  EXPECT_FALSE(std::filesystem::exists(tmp.file("x.obj")));
}

TEST_F(ClientCli, BadInputExitsTwoNamingFileAndLine) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session("icosphere:3").session_id();
  TempDir tmp;
  const std::string path = tmp.file("bad.jsonl");
  std::ofstream(path) << "{\"begin\":{\"brush\":{\"tool\":\"BRUSH_TOOL_DRAW\",\"radius\":0.1,"
                         "\"detailMode\":\"DETAIL_MODE_CONSTANT\",\"detailSize\":0.01}}}\n"
                         "\n"
                         "{\"dab\":{\"poynt\":{}}}\n";
  const ProcessResult r = cli({"replay", id, "--strokes", path});
  EXPECT_TRUE(exited_with(r, 2)) << show(r);
  EXPECT_NE(r.err.find(path + ":3: "), std::string::npos) << show(r);
  EXPECT_EQ(get_session(id).seq(), 0u) << "nothing of a bad file is sent";

  const ProcessResult malformed =
      cli({"replay", id, "--strokes", test_data("bad/malformed.jsonl")});
  EXPECT_TRUE(exited_with(malformed, 2)) << show(malformed);
  EXPECT_NE(malformed.err.find("malformed.jsonl:"), std::string::npos) << show(malformed);

  const ProcessResult empty_event = [&] {
    std::ofstream(tmp.file("empty.jsonl")) << "{}\n";
    return cli({"replay", id, "--strokes", tmp.file("empty.jsonl")});
  }();
  EXPECT_TRUE(exited_with(empty_event, 2)) << show(empty_event);
  EXPECT_NE(empty_event.err.find("empty.jsonl:1: stroke event has none of"), std::string::npos)
      << show(empty_event);

  const ProcessResult missing = cli({"replay", id, "--strokes", tmp.file("missing.jsonl")});
  EXPECT_TRUE(exited_with(missing, 2)) << show(missing);
  EXPECT_NE(missing.err.find("missing.jsonl: cannot open"), std::string::npos) << show(missing);

  std::ofstream(tmp.file("mesh.stl")) << "solid x\n";
  const ProcessResult bad_mesh = cli({"create", "x", "--mesh", tmp.file("mesh.stl")});
  EXPECT_TRUE(exited_with(bad_mesh, 2)) << show(bad_mesh);
  const ProcessResult bad_primitive = cli({"create", "x", "--primitive", "blob"});
  EXPECT_TRUE(exited_with(bad_primitive, 2)) << show(bad_primitive);
  EXPECT_NE(bad_primitive.err.find("INVALID_ARGUMENT"), std::string::npos) << show(bad_primitive);

  for (const std::vector<std::string>& args :
       {std::vector<std::string>{},
        {"frobnicate"},
        {"create", "x"},
        {"info"},
        {"list", "--bogus"},
        {"export", id, "--format", "stl", "--out", tmp.file("x")},
        {"replay", id},
        {"replay", id, "--strokes", path, "--rate", "fast"},
        {"watch", id, "--seconds", "0"}}) {
    const ProcessResult u = cli(args);
    EXPECT_TRUE(exited_with(u, 2)) << (args.empty() ? "(none)" : args[0]) << ": " << show(u);
    EXPECT_NE(u.err.find("usage:"), std::string::npos) << show(u);
  }
}

TEST_F(ClientCli, HelpForEveryCommand) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const ProcessResult top = cli({"--help"});
  ASSERT_TRUE(exited_with(top, 0)) << show(top);
  for (const char* c : {"create", "list", "info", "export", "replay", "watch", "delete"}) {
    EXPECT_NE(top.out.find(std::string("  ") + c + " "), std::string::npos) << c;
    const ProcessResult r = cli({c, "--help"});
    EXPECT_TRUE(exited_with(r, 0)) << c << ": " << show(r);
    EXPECT_NE(r.out.find(std::string("usage: sculpt-client [--server HOST:PORT] ") + c),
              std::string::npos)
        << show(r);
  }
}

// watch --seconds 2 while someone sculpts: two (at most three) lines, deltas counted.
TEST_F(ClientCli, WatchPrintsOneLinePerSecondWhileSomeoneSculpts) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session("icosphere:3").session_id();
  Participant ada(*client_, id, "ada", 1);
  ASSERT_TRUE(ada.wait_ready());
  auto watching = std::async(std::launch::async, [&] {
    return cli({"watch", id, "--seconds", "2"});
  });
  // sculpt for about 2.5 s: a dab every 20 ms
  const auto dabs = arc_dabs(125, 0.2, 0.0, 6.0);
  ASSERT_NE(ada.send(client::make_begin(test_brush())), 0u);
  for (const auto& d : dabs) {
    ASSERT_NE(ada.send(d), 0u);
    ada.pump_for(milliseconds(20));
  }
  ASSERT_NE(ada.send(client::make_end()), 0u);
  ASSERT_TRUE(ada.wait_all_answered());
  ASSERT_EQ(watching.wait_for(std::chrono::seconds(30)), std::future_status::ready);
  const ProcessResult r = watching.get();
  ASSERT_TRUE(exited_with(r, 0)) << show(r);
  const auto out = lines_of(r.out);
  EXPECT_GE(out.size(), 2u) << show(r);
  EXPECT_LE(out.size(), 3u) << show(r);
  std::uint64_t deltas = 0;
  for (const std::string& line : out) {
    EXPECT_EQ(line.rfind("t=", 0), 0u) << line;
    for (const char* key : {" seq=", " deltas=", " chunks=", " bytes=", " faces="})
      EXPECT_NE(line.find(key), std::string::npos) << key << " in " << line;
    const std::size_t p = line.find(" deltas=");
    if (p != std::string::npos) deltas += std::strtoull(line.c_str() + p + 8, nullptr, 10);
  }
  EXPECT_GT(deltas, 0u) << "the viewer saw no delta while ada sculpted: " << show(r);
}

}  // namespace
}  // namespace sculpt::integration
