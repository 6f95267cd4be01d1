#pragma once
// The session layer's metrics (served on /metrics by net/). Every session of a server
// shares one set; a null SessionMetrics* (unit tests) records nothing.

#include "telemetry/metrics.h"

namespace sculpt::session {

struct SessionMetrics {
  telemetry::Counter& events_applied;
  telemetry::Counter& dabs_applied;
  telemetry::Counter& events_refused;
  telemetry::Counter& chunks_encoded;
  telemetry::Counter& chunk_bytes_encoded;
  telemetry::Counter& snapshots_sent;
  telemetry::Counter& checkpoints;
  telemetry::Counter& regrids;
  telemetry::Histogram& dab_apply_seconds;       // engine time of one dab
  telemetry::Histogram& dab_to_publish_seconds;  // arrival -> durable, encoded, in outboxes
  telemetry::Histogram& store_append_seconds;    // one tick's log append (one fsync)
  telemetry::Histogram& chunk_encode_seconds;    // one chunk's Draco encode
  telemetry::Gauge& participants;
  telemetry::Gauge& outbox_pending_bytes;  // chunk bytes queued for recipients, all sessions

  explicit SessionMetrics(telemetry::Registry& r);
};

}  // namespace sculpt::session
