#pragma once
// A live connection to one session: a Join (participant) or Watch (viewer) stream whose
// every Snapshot and Delta is applied to a Replica on the connection's own thread, the
// answers (Ack / EventError) to the caller's events recorded by client_seq with their
// receive times, the latency of each own dab (send -> the Delta naming it in `dabs`), and
// reconnection with backoff after a dropped stream, resuming from the replica's seq.
//
//   ConnectionOptions o;
//   o.target = "127.0.0.1:50051";
//   o.session_id = id;
//   o.display_name = "ada";
//   grpc::Status st;
//   std::unique_ptr<Connection> c = Connection::open(o, &st);   // null: st says why
//   c->send(make_begin(brush));
//   for (...) c->send(make_dab(p, n));                          // client_seq assigned here
//   c->send(make_end());
//   c->wait_all_answered(std::chrono::seconds(10));
//   std::uint64_t sum = c->with_replica([](const Replica& m) { return m.checksum(); });
//   c->close();
//
// Reconnection. When the stream ends with UNAVAILABLE, CANCELLED, UNKNOWN, INTERNAL or
// ABORTED (a network drop, a server killed or restarted, "server shutting down", a replica
// that stopped serving the session: docs/cluster.md) and the connection was not closed, the
// thread reconnects on a fresh channel with exponential backoff, bounded by ReconnectPolicy
// (attempts and total time), sending Hello.resume_after_seq (WatchRequest.resume_after_seq)
// = replica.seq(). Every drop is logged (ConnectionOptions::log) with the replica that ended
// it and the `x-sculpt-owner` it named, if any; the new stream goes through the same target
// (a proxy routes it to the session's replica now). A first open that ends with UNAVAILABLE
// after reaching the target (a proxy without a replica for the session, a replica that does
// not serve it now) is retried the same way within open_timeout. The server answers
// with a Delta of what changed since (counted in ConnectionStats::resumed_with_delta) or a
// Snapshot (resumed_with_snapshot). Each later Hello carries the Joined.author of the
// first stream, so undo and redo keep acting on this connection's own strokes. Any other end
// (NOT_FOUND, INVALID_ARGUMENT, OK after close(), exhausted reconnect bounds) is final: state()
// becomes kFailed or kClosed and final_status() says why.
//
// Events while disconnected (the policy). send() never queues and never re-sends: while
// the connection is not live it refuses the event at once (SendResult::status UNAVAILABLE,
// nothing sent, no client_seq used). An event sent on a stream that then dropped before its
// answer came is recorded as EventOutcome::kLost: the server may or may not have applied it
// (if it did, and it was persisted, the replica shows it after the resume). A stroke open at
// the drop is ended by the server when the stream goes away, so after a reconnect the caller
// must begin a new one: until it sends a StrokeBegin, send() refuses a Dab or StrokeEnd
// locally with FAILED_PRECONDITION ("stroke interrupted by a reconnect").
//
// A replica that refuses a message (a Delta that does not fit it) is never left diverged:
// the connection records the refusal (replica_errors(), ConnectionStats::resyncs) and
// rejoins without a resume point, i.e. with a full snapshot.
//
// Verified resumes (ConnectionOptions::verify_resume, on by default). A resume Delta carries
// no checksum, so after one the connection asks GetSession and, when the session is still
// at the replica's seq, compares checksums; a mismatch is recorded (replica_errors(),
// ConnectionStats::resume_mismatches) and answered by a rejoin with a full snapshot before
// the connection counts as live again. This guards against a server that answers a resume
// with a Delta its replica cannot follow (seen: the seq of a restart, docs/client.md).
//
// Threads: every public method may be called from any thread; each takes one internal lock
// briefly (with_replica() holds it while its function runs: keep that short). Every wait is
// bounded by its timeout. The destructor closes the connection (bounded).

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "lib/replica.h"
#include "lib/session_client.h"
#include "sculpt/v1/sculpt.pb.h"

namespace sculpt::client {

// How a dropped stream is retried: the backoff of RetryPolicy (session_client.h), bounded by
// attempts and by max_total after the drop (30 s here: a restarted server replays its log
// first). The first attempt after a drop is made at once; after failed attempt `failed`
// (0-based) the thread waits backoff_delay(policy, failed).
struct ReconnectPolicy : RetryPolicy {
  ReconnectPolicy() { max_total = std::chrono::milliseconds(30000); }
  // Attempts per drop before giving up; 0: never reconnect (a drop is final).
  int max_attempts = 20;
  // One attempt: channel connected, then Joined and the first Snapshot or Delta received.
  std::chrono::milliseconds attempt_timeout{5000};
};

struct ConnectionOptions {
  std::string target = "127.0.0.1:50051";  // host:port
  std::string session_id;
  // The session's key (sent as x-sculpt-key with every stream and GetSession) and the
  // operator token (authorization: Bearer); empty: none.
  std::string key;
  std::string operator_token;
  // Join as this participant (1..64 bytes); ignored for a viewer.
  std::string display_name = "sculpt-client";
  // Watch (no events) instead of Join.
  bool viewer = false;
  ChannelOptions channel;
  // The first open: channel connect + Joined + the first Snapshot/Delta must come within it.
  // Only UNAVAILABLE from a target that was reached is retried (see above); any other failure
  // is open()'s status at once.
  std::chrono::milliseconds open_timeout{10000};
  ReconnectPolicy reconnect;
  // Where drops and retries are logged; empty: stderr.
  LogSink log;
  // After a resume answered by a Delta, check the replica against GetSession (see above).
  bool verify_resume = true;
  // Overall deadline of each stream; zero = none. Tests set one as a backstop.
  std::chrono::milliseconds stream_deadline{0};
  // The client_seq of the first event; each send() takes the next number.
  std::uint64_t first_client_seq = 1;
};

enum class ConnectionState {
  kLive,          // a stream is open and has its first Snapshot/Delta
  kReconnecting,  // the stream dropped; the thread is retrying (send() refuses)
  kClosed,        // close() was called
  kFailed,        // the stream ended for good (final_status() says why)
};
const char* connection_state_name(ConnectionState state);

// What became of one sent event.
struct EventOutcome {
  enum Kind { kPending, kAcked, kRefused, kLost };
  Kind kind = kPending;
  std::uint64_t seq = 0;  // kAcked: the session-wide seq the event got
  v1::EventError error;   // kRefused: the server's error; kLost: UNAVAILABLE, why
  bool is_dab = false;
  std::chrono::steady_clock::time_point sent_at;
  std::chrono::steady_clock::time_point answered_at;  // when the reader received the answer
  // Dabs: when the Delta naming the dab arrived (unset until then).
  std::optional<std::chrono::steady_clock::time_point> delta_at;
  // Dabs: the stream dropped before a Delta named it (a resume Delta names no dabs).
  bool delta_missed = false;
};

// The result of send().
struct SendResult {
  std::uint64_t client_seq = 0;  // 0 when nothing was sent
  grpc::Status status;           // OK when written to the stream
  bool ok() const { return status.ok(); }
};

struct ConnectionStats {
  std::uint64_t messages_received = 0;
  std::uint64_t bytes_received = 0;  // serialized ServerMessage bytes, all streams
  std::uint64_t snapshots = 0;       // applied
  std::uint64_t deltas = 0;          // applied
  std::uint64_t chunks_updated = 0;  // ChunkUpdates in applied deltas and snapshots
  std::uint64_t chunks_removed = 0;
  std::uint64_t events_sent = 0;
  std::uint64_t acks = 0;
  std::uint64_t errors = 0;      // EventErrors received
  std::uint64_t lost = 0;        // events whose answer a drop took away
  std::uint64_t drops = 0;       // streams that ended and were retried
  std::uint64_t reconnects = 0;  // successful rejoins after a drop
  std::uint64_t reconnect_attempts = 0;
  std::uint64_t resumed_with_delta = 0;     // rejoins (with resume_after_seq > 0) answered
  std::uint64_t resumed_with_snapshot = 0;  // ... by a Delta / by a Snapshot
  std::uint64_t resyncs = 0;                // replica refusals that forced a full snapshot
  std::uint64_t resumes_verified = 0;       // resume Deltas whose result matched GetSession
  std::uint64_t resumes_unverified = 0;     // ... that could not be checked (the seq moved on)
  std::uint64_t resume_mismatches = 0;      // ... that left the replica different: resynced
  std::uint64_t seq = 0;                    // replica seq
  std::size_t faces = 0;                    // replica faces
  std::size_t chunks = 0;                   // replica chunks
};

class Connection {
 public:
  // Connects, opens the stream and waits (bounded by options.open_timeout) for Joined and
  // the first Snapshot or Delta. Null on failure with the reason in *status: the status the
  // server ended the stream with (NOT_FOUND for an unknown session, ...), UNAVAILABLE
  // naming the target when the channel did not connect, DEADLINE_EXCEEDED when the
  // snapshot did not come in time.
  static std::unique_ptr<Connection> open(const ConnectionOptions& options, grpc::Status* status);

  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  // Sends one event with the next client_seq (a Dab also gets it as Dab.client_seq, so the
  // Delta naming it gives its latency). Refused without sending (see the policy above) when
  // the connection is not live, for a viewer, or for a Dab/End after a reconnect broke the
  // caller's stroke. May block while gRPC flow control holds the write.
  SendResult send(v1::StrokeEvent event);
  // Sends a Cursor (no client_seq, no answer expected). False when not sent.
  bool send_cursor(const v1::Vec3& position);

  // Bounded waits; each returns whether its condition holds.
  bool wait_live(std::chrono::milliseconds timeout) const;
  bool wait_answered(std::uint64_t client_seq, std::chrono::milliseconds timeout) const;
  // Every sent event acked, refused or lost.
  bool wait_all_answered(std::chrono::milliseconds timeout) const;
  // Every sent dab named by a Delta (or refused / lost).
  bool wait_all_dabs_seen(std::chrono::milliseconds timeout) const;
  // The replica at seq >= `seq`.
  bool wait_seq(std::uint64_t seq, std::chrono::milliseconds timeout) const;
  // Waits until `done(stats())` is true (re-checked after every applied message).
  bool wait_until(const std::function<bool(const ConnectionStats&)>& done,
                  std::chrono::milliseconds timeout) const;

  // Runs `f(const Replica&)` under the lock and returns its result.
  template <class F>
  auto with_replica(F&& f) const {
    std::lock_guard<std::mutex> lock(mutex_);
    return f(replica_);
  }
  Replica replica_copy() const;

  ConnectionState state() const;
  // Why the connection is closed or failed (OK before that, and after close()).
  grpc::Status final_status() const;
  // The status of the most recent stream end, retried or not (OK when none ended yet).
  grpc::Status last_drop_status() const;
  ConnectionStats stats() const;
  // The participant id of the current stream (0 for a viewer).
  std::uint32_t participant_id() const;
  // The server replica of the current stream, its x-sculpt-replica (the last one while
  // reconnecting).
  std::string served_by() const;
  // The newest Presence received.
  v1::Presence presence() const;

  std::optional<EventOutcome> outcome(std::uint64_t client_seq) const;
  // Every sent event, by client_seq.
  std::map<std::uint64_t, EventOutcome> outcomes() const;
  // Send -> Delta latency of every own dab named by a delta, ms, in client_seq order.
  std::vector<double> dab_latencies_ms() const;
  // Send -> Ack latency of every acked event, ms, in client_seq order.
  std::vector<double> ack_latencies_ms() const;
  // Every replica refusal, oldest first (each forced a resync).
  std::vector<std::string> replica_errors() const;

  // Simulates a network drop: cancels the current stream from the client side; the
  // connection then reconnects as after any drop (resume_after_seq = replica seq). False
  // when not live.
  bool simulate_drop();

  // Half-closes the stream and waits (bounded) for the server to end it; no reconnect after.
  // Idempotent; returns the stream's final status (OK for a clean end).
  grpc::Status close(std::chrono::milliseconds timeout = std::chrono::seconds(5));

 private:
  explicit Connection(ConnectionOptions options);
  struct Stream;

  // The thread: pump the live stream, reconnect after drops.
  void run();
  // Opens a stream (fresh channel) with this resume point; waits up to `timeout` for the first
  // Snapshot/Delta (applying what comes). Returns the stream, or null with *status and
  // *reached (whether the channel got to anyone: false for a target that is down).
  std::shared_ptr<Stream> attach(std::uint64_t resume_after_seq, std::chrono::milliseconds timeout,
                                 grpc::Status* status, bool* reached = nullptr);
  // One line about a stream that ended with `status` (its replica and owner, if known).
  void log_end(Stream& stream, const grpc::Status& status, const std::string& next);
  // After a resume Delta: the replica against GetSession (verify_resume). False with *status
  // (and need_resync_ set) on a mismatch.
  bool verify_resume(Stream& stream, std::chrono::milliseconds timeout, grpc::Status* status);
  // Applies one message under the lock; false when the replica refused it.
  bool handle_locked(const Received& r, Stream& stream);
  void mark_unanswered_lost_locked(const std::string& why);

  const ConnectionOptions options_;

  mutable std::mutex mutex_;
  mutable std::condition_variable cv_;
  Replica replica_;
  ConnectionState state_ = ConnectionState::kReconnecting;
  grpc::Status final_status_;
  grpc::Status last_drop_status_;
  ConnectionStats stats_;
  std::uint32_t participant_id_ = 0;
  std::string author_;  // Joined.author of the first stream, sent in every later Hello
  std::string served_by_;
  v1::Presence presence_;
  std::map<std::uint64_t, EventOutcome> outcomes_;
  std::uint64_t next_client_seq_;
  std::uint64_t unanswered_ = 0;
  std::uint64_t dabs_unseen_ = 0;
  bool stroke_open_ = false;         // the caller's stroke, as sent on the current stream
  bool stroke_interrupted_ = false;  // a drop ended it; a Begin clears this
  std::vector<std::string> replica_errors_;
  std::shared_ptr<Stream> stream_;  // the current stream (null while reconnecting)
  bool closing_ = false;
  std::chrono::milliseconds close_timeout_{5000};
  bool drop_requested_ = false;
  bool need_resync_ = false;  // the replica refused a message: the next join asks for a snapshot

  std::mutex close_mutex_;  // serializes close() (it joins the thread)
  std::thread thread_;
};

}  // namespace sculpt::client
