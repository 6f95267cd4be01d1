#pragma once
// One simulated sculptor of `sculpt-load`: its own channel (own TCP connection) and Join
// stream, a seeded stroke generator, a sender that paces dabs on an absolute schedule, and a
// consumer thread that takes every server message as soon as the stream's reader thread
// has it (latency from Received::received_at), keeps the replica and the counters. A client
// without a replica has nothing slow to do per message: its reader thread handles each
// message itself (StreamOptions::on_message), and the consumer thread only waits for the
// end.
//
// Threads: run_phase() and end_open_stroke() on one sender thread at a time (the
// coordinator's, or one it starts per phase); the consumer thread is the client's own;
// every other method may be called from any thread. Every wait is bounded by its argument.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "lib/replica.h"
#include "lib/session_client.h"
#include "load/options.h"
#include "load/strokes.h"

namespace sculpt::load {

using Clock = std::chrono::steady_clock;

// Where an error happened: a phase index (>= 0), or before the first phase / after the last.
inline constexpr int kStageSetup = -1;
inline constexpr int kStageVerify = -2;

// Every error of a run, by stage and kind, with the first few messages kept for the report.
// Thread-safe.
class ErrorLog {
 public:
  void add(int stage, const std::string& kind, const std::string& message, std::uint64_t count = 1);
  std::uint64_t total() const;
  std::uint64_t in_stage(int stage) const;
  std::map<std::string, std::uint64_t> by_kind() const;
  std::vector<std::string> samples() const;

  static constexpr std::size_t kMaxSamples = 20;

 private:
  mutable std::mutex mutex_;
  std::uint64_t total_ = 0;
  std::map<int, std::uint64_t> by_stage_;
  std::map<std::string, std::uint64_t> by_kind_;
  std::vector<std::string> samples_;
};

// What the clients of a run share.
struct RunContext {
  ErrorLog errors;
  std::atomic<int> stage{kStageSetup};  // the coordinator's current stage
};

// One phase of sending: every client sends `rate` dabs per second from `start` until `end`
// or until it sent `max_dabs` dabs in the phase (0: no limit).
struct Phase {
  int index = 0;
  double rate = 60.0;
  Clock::time_point start;
  Clock::time_point end;
  std::uint64_t max_dabs = 0;
};

// A client's counters (monotonic over the run).
struct ClientCounters {
  std::uint64_t events_sent = 0, dabs_sent = 0, strokes = 0, bytes_out = 0;
  std::uint64_t acks = 0, event_errors = 0, deltas = 0, snapshots = 0, bytes_in = 0;
  std::uint64_t dabs_confirmed = 0, unknown_dabs = 0;
  std::uint64_t late_dabs = 0;     // sent more than one interval after their slot
  std::uint64_t missed_slots = 0;  // slots skipped after falling more than 250 ms behind
  double max_lag_ms = 0.0;         // worst lateness of a dab against its slot
  ClientCounters& operator+=(const ClientCounters& o);
  ClientCounters operator-(const ClientCounters& o) const;
};

struct ClientSetup {
  int index = 0;
  std::string target;
  bool tls = false;     // ChannelOptions::tls
  std::string ca_file;  // ChannelOptions::ca_file
  std::string session_id;
  std::string key;             // the session's editor key (x-sculpt-key)
  std::string operator_token;  // empty: none
  std::uint64_t seed = 0;      // the stroke generator's (client_seed(run seed, index))
  StrokeOptions strokes;
  bool keep_replica = true;
};

enum class JoinOutcome { kOk, kUnreachable, kRefused, kFailed };

class LoadClient {
 public:
  LoadClient(ClientSetup setup, RunContext& context);
  ~LoadClient();
  LoadClient(const LoadClient&) = delete;
  LoadClient& operator=(const LoadClient&) = delete;

  // Opens the channel (waiting up to `connect_timeout` for it to connect) and the Join
  // stream, and waits up to `ready_timeout` more for Joined and the first Snapshot.
  // kUnreachable: the channel did not connect; kRefused: the server refused the session
  // (NOT_FOUND, INVALID_ARGUMENT); kFailed: anything else.
  JoinOutcome join(std::chrono::milliseconds connect_timeout,
                   std::chrono::milliseconds ready_timeout, std::string* error);

  // Sends on the calling thread for one phase: the k-th dab slot is at phase.start +
  // (offset_fraction + k) / rate (absolute, so there is no drift); a stroke begins at the
  // first slot after its pause and ends right after its last dab. A client more than 250 ms
  // behind its schedule skips the slots it missed (counted in missed_slots). Returns early
  // when stop() was called or a write failed.
  void run_phase(const Phase& phase, double offset_fraction);
  // Ends the open stroke, if any (after the last phase).
  void end_open_stroke();
  // Makes run_phase() return at once (any thread).
  void stop();

  // Every sent event answered (Ack or EventError of the newest client_seq), by `deadline`.
  bool wait_answered(Clock::time_point deadline);
  // Every sent dab named by a delta or refused, by `deadline`.
  bool wait_confirmed(Clock::time_point deadline);
  // A snapshot or delta of seq >= `seq` applied, by `deadline`.
  bool wait_seq(std::uint64_t seq, Clock::time_point deadline);

  // The newest seq seen, and the replica's checksum at it (nullopt without a replica).
  std::uint64_t seen_seq() const;
  std::optional<std::uint64_t> replica_checksum() const;
  std::size_t replica_faces() const;
  bool keeps_replica() const { return setup_.keep_replica; }

  // Half-closes the stream, drains it (up to `timeout`) and joins the consumer; a final
  // status other than OK is an error.
  void finish(std::chrono::milliseconds timeout);

  ClientCounters counters() const;
  std::uint64_t pending_dabs() const;
  // Latencies (ms) received since the previous call (the progress line).
  std::vector<float> take_recent();
  // Latencies (ms) of the dabs sent in phase `index` received so far.
  std::vector<float> phase_samples(int index) const;

  const ClientSetup& setup() const { return setup_; }

 private:
  struct Pending {
    Clock::time_point sent_at;
    int phase = 0;
  };

  void consume();
  void handle(const client::Received& r);
  // Applies a snapshot or delta to the replica (when kept) and records its seq.
  void apply_to_replica(const sculpt::v1::ServerMessage& m, std::uint64_t seq, bool snapshot);
  bool send_event(sculpt::v1::StrokeEvent event, bool is_dab, int phase);
  // Waits until `until` or stop(); false when stopped.
  bool sleep_until(Clock::time_point until);
  void error(const std::string& kind, const std::string& message, std::uint64_t count = 1);

  ClientSetup setup_;
  RunContext& context_;
  StrokeGenerator generator_;

  std::unique_ptr<client::SessionClient> client_;
  std::unique_ptr<client::JoinStream> stream_;
  std::thread consumer_;

  // sender state (sender thread only)
  std::optional<PlannedStroke> stroke_;
  std::size_t stroke_dab_ = 0;
  Clock::time_point pause_until_{};
  std::uint64_t next_client_seq_ = 1;
  std::uint64_t next_stroke_id_ = 1;
  bool write_failed_ = false;

  // shared state
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool stopping_ = false;   // stop(): senders return
  bool finishing_ = false;  // finish(): the stream's end is expected
  bool joined_ = false, has_seq_ = false, ended_ = false;
  std::uint64_t seen_seq_ = 0;
  std::uint64_t last_sent_client_seq_ = 0;
  std::uint64_t answered_client_seq_ = 0;
  std::unordered_map<std::uint64_t, Pending> pending_;
  std::vector<float> recent_;
  std::vector<std::vector<float>> by_phase_;

  mutable std::mutex replica_mutex_;
  client::Replica replica_;

  // counters (each written by one thread)
  std::atomic<std::uint64_t> events_sent_{0}, dabs_sent_{0}, strokes_{0}, bytes_out_{0};
  std::atomic<std::uint64_t> acks_{0}, event_errors_{0}, deltas_{0}, snapshots_{0};
  std::atomic<std::uint64_t> dabs_confirmed_{0}, unknown_dabs_{0};
  std::atomic<std::uint64_t> late_dabs_{0}, missed_slots_{0};
  std::atomic<std::int64_t> max_lag_ns_{0};
};

}  // namespace sculpt::load
