#pragma once
// What the integration tests share: a fixture that runs one real server per test, a
// participant (a Join stream + a replica + its acks, errors and latencies), procedurally
// generated strokes on the unit sphere, the offline replay's fingerprint, a tiny HTTP GET
// and a PLY reader.
//
// Every wait is bounded: pump_until() and friends take a timeout, streams get an overall
// deadline (kStreamDeadline), unary calls the client's default deadline.

#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "integration/server_process.h"
#include "lib/events.h"
#include "lib/replica.h"
#include "lib/session_client.h"
#include "sculpt/v1/sculpt.pb.h"
#include "support/temp_dir.h"

namespace sculpt::integration {

namespace v1 = sculpt::v1;
using std::chrono::milliseconds;
using Clock = std::chrono::steady_clock;

// Backstop deadline of every stream a test opens (each test ends well before it).
inline constexpr milliseconds kStreamDeadline{90000};
// How long a test waits for one expected message (an ack, the snapshot, a delta).
inline constexpr milliseconds kWait{15000};

client::StreamOptions test_stream_options();

// --- strokes on the unit sphere ------------------------------------------------------------

// The point at longitude `lon` and latitude `lat` (radians) of the unit sphere: a dab's
// position, and its outward normal.
v1::Vec3 sphere_point(double lon, double lat);
// A Draw brush with constant detail: radius 0.15, strength 0.3, detail 0.03 world units
// (coarse enough that a few hundred dabs keep icosphere:3 small).
v1::BrushSettings test_brush();
// `n` dabs along the latitude circle `lat` from longitude lon0 to lon1 (both included),
// Dab.client_seq left 0 (Participant::send sets it).
std::vector<v1::StrokeEvent> arc_dabs(int n, double lat, double lon0, double lon1);

// --- the offline replay ---------------------------------------------------------------------

// Writes `events` as a stroke file (JSON Lines of StrokeEvent via MessageToJsonString) at
// `path`; false with a message on failure.
bool write_stroke_file(const std::string& path, const std::vector<v1::StrokeEvent>& events,
                       std::string* error);
// Runs `sculpt-server replay --base SPEC --strokes FILE [--checkpoint-every N]` (the binary
// under test) and returns the "fingerprint" of its JSON report as a number; nullopt with a
// message on failure. Pass the server's --checkpoint-every as `checkpoint_every` to reproduce
// a session that checkpointed (0: the server never did).
std::optional<std::uint64_t> replay_fingerprint(const std::string& base_spec,
                                                const std::vector<v1::StrokeEvent>& events,
                                                const std::string& work_dir, std::string* error,
                                                std::uint64_t checkpoint_every = 0);
std::string hex64(std::uint64_t v);

// --- HTTP and Prometheus --------------------------------------------------------------------

struct HttpResponse {
  int status = 0;  // 0: no response (the error says why)
  std::string headers;
  std::string body;
  std::string error;
};
// GET http://127.0.0.1:PORT/PATH with HTTP/1.0 and Connection: close, bounded by `timeout`.
HttpResponse http_get(int port, const std::string& path, milliseconds timeout = milliseconds(5000));
// The same for any method, with a body (Content-Length set) and more header lines
// ("Authorization: Bearer x").
HttpResponse http_request(int port, const std::string& method, const std::string& path,
                          const std::string& body, const std::vector<std::string>& headers,
                          milliseconds timeout = milliseconds(5000));
// The sum of every sample of metric `name` (any labels) in a Prometheus text exposition;
// nullopt when there is none.
std::optional<double> metric_sum(const std::string& text, const std::string& name);
// The sample lines whose metric name contains `fragment`, for messages.
std::string metric_lines_containing(const std::string& text, const std::string& fragment);

// --- mesh files -----------------------------------------------------------------------------

struct PlyInfo {
  bool ok = false;
  std::string error;
  std::string format;  // ascii, binary_little_endian, binary_big_endian
  std::size_t vertices = 0;
  std::size_t faces = 0;
  std::size_t non_triangles = 0;  // faces with other than 3 corners
};
// Parses a whole PLY file (header and every element) and checks every face index is in range.
PlyInfo parse_ply(const std::string& bytes);
// The number of `f` lines of an OBJ file.
std::size_t obj_face_count(const std::string& text);

// --- a participant ---------------------------------------------------------------------------

// A Join stream and everything the tests check about it. Not thread-safe: one test thread
// sends and pumps.
class Participant {
 public:
  // Opens Join with a Hello for `session_id` (resume_after_seq as given). Client numbers of
  // events start at `first_client_seq` (give each participant its own range so a dab number
  // in someone else's delta is detected).
  Participant(client::SessionClient& client, const std::string& session_id,
              const std::string& display_name, std::uint64_t first_client_seq = 1,
              std::uint64_t resume_after_seq = 0,
              const client::StreamOptions& options = test_stream_options());
  // With an existing replica (a resume keeps the replica of the previous connection).
  Participant(client::SessionClient& client, const std::string& session_id,
              const std::string& display_name, std::uint64_t first_client_seq,
              std::uint64_t resume_after_seq, client::Replica replica,
              const client::StreamOptions& options = test_stream_options());
  // With a Hello of the test's own (Hello.author, a resume).
  Participant(client::SessionClient& client, const v1::Hello& hello, std::uint64_t first_client_seq,
              client::Replica replica = {},
              const client::StreamOptions& options = test_stream_options());

  // Sends one event with the next client number (a dab also gets it as Dab.client_seq);
  // returns that number, 0 when the write failed.
  std::uint64_t send(v1::StrokeEvent event);

  // Takes messages until `done()` is true or `timeout` passes (or the stream ends and
  // nothing is queued); true when done() became true. Applies snapshots and deltas to the
  // replica (a refused one is a test failure, recorded in apply_errors).
  bool pump_until(const std::function<bool()>& done, milliseconds timeout = kWait);
  // Takes whatever arrives within `duration`.
  void pump_for(milliseconds duration);
  // Joined and the first snapshot or delta received.
  bool wait_ready(milliseconds timeout = kWait);
  // The Ack or EventError of `client_seq` received.
  bool wait_answered(std::uint64_t client_seq, milliseconds timeout = kWait);
  // Every event sent so far answered.
  bool wait_all_answered(milliseconds timeout = kWait);
  // The replica at seq >= `seq`.
  bool wait_replica_seq(std::uint64_t seq, milliseconds timeout = kWait);

  client::JoinStream& stream() { return *stream_; }
  client::Replica& replica() { return replica_; }
  const client::Replica& replica() const { return replica_; }

  // What was received.
  std::optional<v1::Joined> joined;
  std::map<std::uint64_t, std::uint64_t> acks;        // client_seq -> seq
  std::map<std::uint64_t, v1::EventError> errors;     // client_seq -> error
  std::vector<std::uint64_t> delta_dabs;              // Delta.dabs in arrival order
  std::vector<v1::ServerMessage::MessageCase> order;  // every message's kind, in order
  std::optional<v1::Presence> presence;
  std::vector<std::string> apply_errors;
  std::uint64_t snapshots = 0, deltas = 0, max_ack_seq = 0;
  // Latencies, ms: send -> Ack, and send -> the Delta listing the dab.
  std::vector<double> ack_ms, delta_ms;
  std::vector<v1::StrokeEvent> sent_events;  // in send order
  std::vector<std::uint64_t> sent_client_seqs;

  std::uint64_t next_client_seq() const { return next_client_seq_; }
  std::size_t answered() const { return acks.size() + errors.size(); }

 private:
  void handle(client::Received r);

  std::unique_ptr<client::JoinStream> stream_;
  client::Replica replica_;
  std::uint64_t next_client_seq_;
  std::map<std::uint64_t, Clock::time_point> sent_at_;
};

// Sends `events` in order keeping at most `window` unanswered (pumping in between), then
// waits for every answer; false when an answer did not come within `timeout` (per wait).
bool send_all(Participant& p, const std::vector<v1::StrokeEvent>& events, std::size_t window = 8,
              milliseconds timeout = kWait);
// begin + `dabs` + end.
std::vector<v1::StrokeEvent> stroke(const v1::BrushSettings& brush,
                                    const std::vector<v1::StrokeEvent>& dabs, bool end = true);

// Ack seqs in client order; a failure when two acks share a seq or they do not grow.
::testing::AssertionResult acks_strictly_increase(const Participant& p);

// The median (0.5) or another quantile of `v` (0 when empty).
double quantile(std::vector<double> v, double q);

// --- the fixture ----------------------------------------------------------------------------

// One real server per test. TearDown prints every server log when the test failed.
//
// Access: every server the fixture starts has an operator (--admin-token-file with
// kOperatorToken), no creation limit (--max-creates-per-hour 0) and an engine budget and a
// queue bound no test stroke reaches (HostileBudget names its own), all
// given before the test's own flags, which may override them. client_ carries no token: it reaches
// a session with the key it remembered from creating it, as a real client does; operator_ is the
// operator (for ListSessions, and for sessions whose key a test withholds).
class ServerTest : public ::testing::Test {
 protected:
  static constexpr const char* kOperatorToken = "integration-operator-token";

  // The server's flags beyond the harness's own; by default a rate limit high enough never
  // to interfere (tests of the limit start their own server).
  static std::vector<std::string> default_args();
  // The flags every fixture server starts with, before the test's (see above).
  std::vector<std::string> access_args() const;

  // Starts server_ (or another server, returned) with these extra flags; fails the test
  // (fatally) when it does not come up.
  void start_server(std::vector<std::string> extra_args = default_args());
  // Another server, owned by the fixture (its log is printed too); null when it did not
  // start (the test has then failed).
  ServerProcess* start_extra_server(std::vector<std::string> extra_args);
  void connect();
  void TearDown() override;

  // Creates a session on `primitive`; fails (fatally) on error.
  v1::SessionInfo create_session(const std::string& primitive = "icosphere:3",
                                 const std::string& name = "test");
  v1::SessionInfo get_session(const std::string& id);

  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<client::SessionClient> client_;
  std::unique_ptr<client::SessionClient> operator_;
  std::vector<std::unique_ptr<ServerProcess>> extra_servers_;
  test::TempDir secrets_{"sculpt-secrets"};  // the operator token's file
};

// Prints a gRPC status for assertion messages.
std::string describe(const grpc::Status& status);

}  // namespace sculpt::integration
