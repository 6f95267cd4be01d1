#pragma once
// Publication: one flush of a session on its way out (session/session.h, "Order of one
// flush"). The acks and the Delta (encoded from the mesh at `seq`) wait here while two
// parts run at once: the store's writer makes the flush's events durable, and a pool
// thread encodes the chunks the strand extracted (`encode`, a ClaimableTask, so that a
// strand that must wait for the flush runs the encode itself when no pool thread has
// started it). The strand goes on applying events meanwhile. The last part to finish posts
// the landing to the strand (Session::finish_part) and sets `done`. At most one is in
// flight per session.

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

#include "engine/spatial/chunk_index.h"
#include "session/chunk_cache.h"
#include "session/participant.h"
#include "session/session_metrics.h"
#include "session/thread_pool.h"
#include "store/session_store.h"

namespace sculpt::session {

// An applied event's Ack, sent once the flush holding it is durable.
struct PendingAck {
  std::shared_ptr<Participant> participant;
  std::uint64_t seq;
  std::uint64_t client_seq;
};

struct Publication {
  std::uint64_t seq = 0;
  std::vector<PendingAck> acks;
  std::vector<Clock::time_point> dab_arrivals;
  std::vector<std::pair<std::shared_ptr<Participant>, std::vector<std::uint64_t>>> recipients;
  bool has_changes = false;  // the seq advanced or chunks changed: a Delta to send
  bool regrid = false;       // the mesh left the grid: a new grid and a snapshot instead
  std::vector<EncodeJob> jobs;
  std::vector<engine::ChunkId> removed;  // chunks that died or lost every face
  Clock::time_point handed_off;          // to the store
  // the encode of `jobs` on the pool (null when they are encoded on the strand or empty)
  std::shared_ptr<ClaimableTask> encode;
  // set by the store's writer thread
  Clock::time_point durable_at;
  std::mutex mutex;
  std::condition_variable finished;  // signalled when done
  int parts_pending = 0;             // the append, and the encode when it runs on the pool
  bool done = false;                 // both parts finished
  store::Status status;
};

}  // namespace sculpt::session
