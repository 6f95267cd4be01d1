// A participant that stops reading must not slow the others, and the server must hold a
// bounded amount for it (coalescing, docs/server.md "Slow consumers"); once it reads again it
// converges.

#include <iostream>

#include "integration/support.h"

namespace {
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif
}  // namespace

namespace sculpt::integration {
namespace {

class SlowConsumer : public ServerTest {};

// A brush that touches most of the sphere without changing topology, so every tick
// re-encodes most chunks (big deltas) while the mesh stays the same size: without coalescing
// a stalled recipient's queue would grow by about a mesh per tick.
v1::BrushSettings wide_brush(bool invert) {
  v1::BrushSettings b = client::make_brush(v1::BRUSH_TOOL_DRAW, 1.2f, 0.05f, 0.02f);
  b.set_topology(false);
  b.set_invert(invert);
  return b;
}

TEST_F(SlowConsumer, StalledReaderDoesNotSlowOthersAndConverges) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session("icosphere:4").session_id();

  Participant live(*client_, id, "live", 1000);
  // note: its own connection with a small fixed HTTP/2 window, so what it does not read
  // stays at the server instead of in this process's gRPC buffers
  client::ChannelOptions slow_channel;
  slow_channel.stream_window_bytes = 64 * 1024;
  slow_channel.bdp_probe = false;
  client::SessionClient slow_client =
      client::SessionClient::connect(server_->grpc_target(), slow_channel);
  slow_client.share_credentials(*client_);
  Participant stalled(slow_client, id, "stalled", 9000);
  ASSERT_TRUE(live.wait_ready());
  ASSERT_TRUE(stalled.wait_ready());
  const std::size_t mesh_bytes = stalled.replica().encoded_bytes();
  ASSERT_GT(mesh_bytes, 0u);

  int stroke_no = 0;
  // sculpts for `duration` keeping 8 events in flight; returns the number of dabs sent
  const auto sculpt_for = [&](milliseconds duration) {
    const auto until = Clock::now() + duration;
    int dabs = 0;
    while (Clock::now() < until) {
      std::vector<v1::StrokeEvent> events =
          stroke(wide_brush(stroke_no % 2 == 1), arc_dabs(20, 0.1 * (stroke_no % 5), 0.0, 6.0));
      ++stroke_no;
      if (!send_all(live, events, 8)) return -1;
      dabs += 20;
    }
    return dabs;
  };

  // baseline, with everyone reading
  ASSERT_GT(sculpt_for(milliseconds(1500)), 0) << "live participant's events not answered";
  const double base_ack_p50 = quantile(live.ack_ms, 0.5);
  const double base_delta_p50 = quantile(live.delta_ms, 0.5);
  const std::size_t base_acks = live.ack_ms.size(), base_deltas = live.delta_ms.size();
  ASSERT_TRUE(stalled.wait_replica_seq(get_session(id).seq()));

  // stall: stop reading, keep sculpting
  stalled.stream().pause_reading();
  const std::uint64_t rss_before = server_->rss_bytes();
  const std::uint64_t live_bytes_before = live.stream().received_bytes();
  const std::uint64_t stalled_bytes_before = stalled.stream().received_bytes();
  // at least 5 s, and on until the live client got twice what the stalled one may be held
  // (a slow build, e.g. under the sanitizers, needs longer for the same workload)
  const std::uint64_t bound = 3 * mesh_bytes + 512 * 1024;
  int stall_dabs = 0;
  for (int round = 0; round < 4; ++round) {
    const int dabs = sculpt_for(milliseconds(round == 0 ? 5000 : 2500));
    ASSERT_GT(dabs, 0) << "live participant's events not answered while the other stalls";
    stall_dabs += dabs;
    if (live.stream().received_bytes() - live_bytes_before > 2 * bound) break;
  }
  const std::uint64_t live_bytes_during = live.stream().received_bytes() - live_bytes_before;
  const std::uint64_t rss_during = server_->rss_bytes();
  const HttpResponse metrics = http_get(server_->http_port(), "/metrics");

  std::vector<double> stall_ack(live.ack_ms.begin() + static_cast<long>(base_acks),
                                live.ack_ms.end());
  std::vector<double> stall_delta(live.delta_ms.begin() + static_cast<long>(base_deltas),
                                  live.delta_ms.end());
  const double stall_ack_p50 = quantile(stall_ack, 0.5), stall_ack_p95 = quantile(stall_ack, 0.95);
  const double stall_delta_p50 = quantile(stall_delta, 0.5);
  std::cerr << "[ info ] mesh " << mesh_bytes << " B encoded; live ack p50 " << base_ack_p50
            << " ms -> " << stall_ack_p50 << " ms (p95 " << stall_ack_p95 << "), delta p50 "
            << base_delta_p50 << " ms -> " << stall_delta_p50 << " ms; " << stall_dabs << " dabs, "
            << live_bytes_during << " B of messages to the live client during the "
            << "stall; server RSS " << rss_before / 1024 << " -> " << rss_during / 1024 << " KiB\n";

  // the others are not slowed down (generous bounds: a 2-core machine under test load)
  EXPECT_LE(stall_ack_p50, std::max(4 * base_ack_p50, base_ack_p50 + 50.0));
  EXPECT_LE(stall_ack_p95, 1000.0);
  EXPECT_FALSE(stall_delta.empty()) << "the live participant got no deltas naming its dabs";
  EXPECT_LE(stall_delta_p50, std::max(4 * base_delta_p50, base_delta_p50 + 100.0));

  // the server's memory for the stalled one stays bounded
  EXPECT_GT(live_bytes_during, 2 * bound)
      << "workload too small to tell coalescing from queueing (test setup)";
  // note: not under AddressSanitizer, whose quarantine of freed memory (256 MiB) grows the
  // RSS with any allocation churn; the outbox gauges below bound the stalled one there too
  if (!kAddressSanitizer) {
    EXPECT_LT(rss_during, rss_before + (64ull << 20)) << "server RSS grew by more than 64 MiB";
  }
  EXPECT_EQ(metrics.status, 200) << metrics.error;
  const std::string pending = metric_lines_containing(metrics.body, "pending");
  std::cerr << "[ info ] /metrics lines with 'pending':\n" << pending;
  for (const std::string name :
       {"sculpt_outbox_pending_bytes", "sculpt_outbox_pending_chunk_bytes"}) {
    if (const auto v = metric_sum(metrics.body, name)) {
      EXPECT_LE(*v, static_cast<double>(bound)) << name;
    }
  }

  // resume: what was held for it is about one coalesced mesh, not the whole history
  stalled.stream().resume_reading();
  const v1::SessionInfo final_info = get_session(id);
  ASSERT_TRUE(stalled.wait_replica_seq(final_info.seq(), milliseconds(30000)))
      << "stalled participant stuck at seq " << stalled.replica().seq() << " of "
      << final_info.seq();
  const std::uint64_t stalled_after = stalled.stream().received_bytes() - stalled_bytes_before;
  std::cerr << "[ info ] stalled participant received " << stalled_after
            << " B from the stall to convergence (bound " << bound << ")\n";
  EXPECT_LE(stalled_after, bound) << "the stalled participant was sent the uncoalesced history";
  EXPECT_EQ(hex64(stalled.replica().checksum()), hex64(final_info.mirror_checksum()));
  EXPECT_TRUE(stalled.apply_errors.empty());
}

TEST_F(SlowConsumer, MetricsEndpointServesPrometheusText) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  create_session("icosphere:2");
  const HttpResponse r = http_get(server_->http_port(), "/metrics");
  ASSERT_EQ(r.status, 200) << r.error << r.headers;
  EXPECT_NE(r.body.find("# TYPE "), std::string::npos) << r.body.substr(0, 500);
  const HttpResponse missing = http_get(server_->http_port(), "/no-such-page");
  EXPECT_EQ(missing.status, 404) << missing.error;
}

}  // namespace
}  // namespace sculpt::integration
