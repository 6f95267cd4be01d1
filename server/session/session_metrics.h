#pragma once
// The session layer's metrics (served on /metrics by net/). Every session of a server
// shares one set; a null SessionMetrics* (unit tests) records nothing.

#include <time.h>

#include <chrono>

#include "telemetry/metrics.h"

namespace sculpt::session {

using Clock = std::chrono::steady_clock;

// Seconds from `t` to now, for the histograms below.
inline double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// CPU time the calling thread has used, in milliseconds: what a dab cost the machine, whatever
// else ran beside it (wall time on a starved machine reads several times the work).
inline double thread_cpu_ms() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) * 1e3 + static_cast<double>(t.tv_nsec) * 1e-6;
}

struct SessionMetrics {
  telemetry::Counter& events_applied;
  telemetry::Counter& dabs_applied;
  telemetry::Counter& events_refused;
  telemetry::Counter& chunks_encoded;
  telemetry::Counter& chunk_encodes_skipped;  // dirty chunks whose quantized geometry held
  telemetry::Counter& flushes;                // flushes that published a delta or acks
  telemetry::Counter& chunk_bytes_encoded;
  telemetry::Counter& snapshots_sent;
  telemetry::Counter& checkpoints;
  telemetry::Counter& regrids;
  telemetry::Counter& events_dropped;            // never applied: the sender left, or shutdown
  telemetry::Counter& events_over_budget;        // refused by a work or memory budget, the dab cap
  telemetry::Counter& store_failures;            // sessions that entered the failing state
  telemetry::Counter& store_recoveries;          // and left it
  telemetry::Histogram& dab_apply_seconds;       // engine time of one dab
  telemetry::Histogram& dab_to_publish_seconds;  // arrival -> durable, encoded, in outboxes
  telemetry::Histogram& store_append_seconds;    // one tick's log append (one fsync)
  telemetry::Histogram& chunk_encode_seconds;    // one chunk's Draco encode
  telemetry::Histogram& dab_cost_ratio;          // a dab's engine time / the model's estimate
  telemetry::Histogram& session_load_seconds;    // a replica's load of a session (re-homing)
  telemetry::Gauge& participants;
  // the strands' backlog: events admitted and not yet handled, and their charged engine time
  telemetry::Gauge& queued_events;
  telemetry::Gauge& queued_engine_seconds;
  telemetry::Gauge& outbox_pending_bytes;  // chunk bytes queued for recipients, all sessions

  explicit SessionMetrics(telemetry::Registry& r);
};

}  // namespace sculpt::session
