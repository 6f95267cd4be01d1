#pragma once
// Outbox: what one recipient (a participant or a viewer) has yet to be sent, coalesced
// (docs/server.md, "Slow consumers": a slow subscriber never stalls the session).
//
// The session's strand pushes; the recipient's connection takes whatever is pending when
// its previous write has finished. Pending chunk updates are keyed by chunk id and only the
// newest version is kept, a removal cancels a pending update of that chunk (and an update a
// pending removal), and a full snapshot supersedes every pending update: so a recipient
// that stops reading holds at most one snapshot plus one update per chunk, however long it
// stalls. Acks, errors and dab numbers are kept up to a bound, the oldest dropped beyond it
// (an Ack for client_seq N implies the sender's earlier events were acked or refused).
//
// Thread-safe: one mutex; the wake callback runs without it held.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "engine/errors.h"
#include "sculpt/v1/sculpt.pb.h"
#include "telemetry/metrics.h"

namespace sculpt::session {

// One chunk's Draco bytes as the session encoded them; shared by every outbox holding it.
struct EncodedChunk {
  std::uint32_t id = 0;
  std::uint64_t version = 0;  // session-wide counter: grows with every encode of any chunk
  std::shared_ptr<const std::string> draco;
};

// How errors are numbered on the wire (EventError.code): the transport's choice, not the
// session's (net/status.h: net::wire_code, the gRPC code number).
using WireCode = std::int32_t (*)(engine::ErrorCode);

struct OutboxLimits {
  std::size_t max_acks = 1024;
  std::size_t max_errors = 256;
  std::size_t max_dabs = 4096;
};

class Outbox {
 public:
  // `pending_bytes` (may be null) is a gauge shared by every outbox of the server: each
  // outbox adds its pending chunk bytes to it and takes them back when sent or dropped.
  explicit Outbox(OutboxLimits limits = {}, telemetry::Gauge* pending_bytes = nullptr)
      : limits_(limits), pending_gauge_(pending_bytes) {}
  ~Outbox();

  // --- producer side (the session's strand) ----------------------------------------
  void push_joined(const v1::Joined& joined);
  // Replaces every pending snapshot, update and removal.
  void push_snapshot(std::shared_ptr<const v1::Snapshot> snapshot);
  // The changes of one tick; `seq` is the newest event they include, `own_dabs` the
  // recipient's Dab.client_seq values among them.
  void push_changes(std::uint64_t seq, const std::vector<EncodedChunk>& updates,
                    const std::vector<std::uint32_t>& removed,
                    const std::vector<std::uint64_t>& own_dabs);
  void push_ack(std::uint64_t seq, std::uint64_t client_seq);
  // A refused event: an EventError with the error's code and message.
  void push_error(const engine::Status& error, std::uint64_t client_seq);
  void push_presence(std::shared_ptr<const v1::Presence> presence);
  // No more pushes: once what is pending has been taken, the stream ends with this status
  // (OK with a message when the participant left). The first close wins.
  void close(engine::Status status);

  // --- consumer side (the connection) -----------------------------------------------
  // Called after every push and close, from the pushing thread, without the outbox lock.
  // clear_wake() returns only once no wake call is running.
  void set_wake(std::function<void()> wake);
  void clear_wake();

  // Appends everything pending to `out` as wire messages, in this order: joined, snapshot,
  // delta, acks, errors (numbered by `wire_code`), presence. Returns false when nothing was
  // pending.
  bool take(std::vector<v1::ServerMessage>& out, WireCode wire_code);
  // True once closed and everything pending has been taken; fills the closing status.
  bool finished(engine::Status* status) const;
  bool closed() const;

  // Bytes of chunk data pending (shared bytes counted once per outbox), for metrics/tests.
  std::size_t pending_chunk_bytes() const;
  // Messages dropped by the bounds above (acks, errors, dab numbers).
  std::uint64_t dropped() const;

 private:
  void wake();
  bool empty_locked() const;
  void add_pending_locked(std::int64_t bytes);  // keeps pending_bytes_ and the gauge

  const OutboxLimits limits_;
  mutable std::mutex mutex_;
  bool has_joined_ = false;
  v1::Joined joined_;
  std::shared_ptr<const v1::Snapshot> snapshot_;
  bool has_delta_ = false;
  std::uint64_t delta_seq_ = 0;
  std::map<std::uint32_t, EncodedChunk> updates_;
  std::set<std::uint32_t> removed_;
  std::deque<std::uint64_t> dabs_;
  std::deque<v1::Ack> acks_;
  struct PendingError {
    engine::Status error;
    std::uint64_t client_seq = 0;
  };
  std::deque<PendingError> errors_;
  std::shared_ptr<const v1::Presence> presence_;
  bool closed_ = false;
  engine::Status close_status_;
  std::uint64_t dropped_ = 0;
  std::int64_t pending_bytes_ = 0;  // chunk bytes of snapshot_ and updates_
  telemetry::Gauge* const pending_gauge_;

  std::mutex wake_mutex_;
  std::function<void()> wake_;
};

}  // namespace sculpt::session
