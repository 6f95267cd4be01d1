#include "session/session_metrics.h"

namespace sculpt::session {
namespace {

// 100 us .. 10 s, about 2.5x apart: dab, encode and fsync times all land mid-range.
const std::vector<double> kSecondsBuckets = {0.0001, 0.00025, 0.0005, 0.001, 0.0025,
                                             0.005,  0.01,    0.025,  0.05,  0.1,
                                             0.25,   0.5,     1.0,    2.5,   10.0};

}  // namespace

SessionMetrics::SessionMetrics(telemetry::Registry& r)
    : events_applied(r.counter("sculpt_events_applied_total", "Stroke events applied and logged")),
      dabs_applied(r.counter("sculpt_dabs_total", "Dabs applied")),
      events_refused(r.counter("sculpt_events_refused_total", "Events refused with an EventError")),
      chunks_encoded(r.counter("sculpt_chunks_encoded_total", "Chunk Draco encodes")),
      chunk_encodes_skipped(
          r.counter("sculpt_chunk_encodes_skipped_total",
                    "Dirty chunks not encoded: their geometry on the session grid did not change")),
      flushes(r.counter("sculpt_flushes_total",
                        "Session flushes (one log append, one encode per changed chunk, one "
                        "delta per recipient)")),
      chunk_bytes_encoded(r.counter("sculpt_chunk_bytes_encoded_total", "Bytes of encoded chunks")),
      snapshots_sent(r.counter("sculpt_snapshots_total", "Full snapshots queued to recipients")),
      checkpoints(r.counter("sculpt_checkpoints_total", "Session checkpoints stored")),
      regrids(r.counter("sculpt_regrids_total", "Sessions moved to a new quantization grid")),
      events_dropped(r.counter("sculpt_events_dropped_total",
                               "Events never applied: their sender left or the server stopped")),
      events_over_budget(r.counter(
          "sculpt_events_over_budget_total",
          "Events refused by a work budget, the queue bound, the dab cost bound or --max-memory")),
      store_failures(r.counter("sculpt_store_failures_total",
                               "Sessions whose store writes failed (a failing or full disk): "
                               "they refuse events and retry until the store works again")),
      store_recoveries(r.counter("sculpt_store_recoveries_total",
                                 "Sessions that reloaded their durable state once the store "
                                 "worked again")),
      dab_apply_seconds(
          r.histogram("sculpt_dab_apply_seconds", "Engine time of one dab", kSecondsBuckets)),
      dab_to_publish_seconds(
          r.histogram("sculpt_dab_latency_seconds",
                      "From a dab's arrival to its delta in every outbox (logged durably first)",
                      kSecondsBuckets)),
      store_append_seconds(r.histogram(
          "sculpt_store_append_seconds",
          "A flush's stroke-log append, from the hand-off to the store's writer until durable",
          kSecondsBuckets)),
      chunk_encode_seconds(
          r.histogram("sculpt_chunk_encode_seconds", "One chunk's Draco encode", kSecondsBuckets)),
      dab_cost_ratio(r.histogram("sculpt_dab_cost_ratio",
                                 "A dab's engine time over the cost model's estimate",
                                 {0.25, 0.5, 0.67, 0.8, 0.9, 1.0, 1.1, 1.25, 1.5, 2.0, 4.0})),
      session_load_seconds(
          r.histogram("sculpt_session_load_seconds",
                      "A replica's load of a session it took the lease of: checkpoint + log replay",
                      kSecondsBuckets)),
      participants(r.gauge("sculpt_clients", "Connected participants and viewers")),
      queued_events(r.gauge("sculpt_queued_events",
                            "Events admitted to the session strands and not yet handled")),
      queued_engine_seconds(
          r.gauge("sculpt_queued_engine_seconds", "Estimated engine time of the queued events")),
      outbox_pending_bytes(r.gauge("sculpt_outbox_pending_bytes",
                                   "Chunk bytes queued for recipients (coalesced), all sessions")) {
}

}  // namespace sculpt::session
