// A session that falls behind (docs/server.md, "Overload"): its lag shows while its events
// wait, it tells its participants (Presence.server_busy) and coalesces, it drops nothing,
// and once it has caught up the lag is zero and the flag is cleared. The lag here comes
// from holding the only pool thread, never from the machine's speed.

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <future>
#include <map>
#include <thread>

#include "codec/chunk_codec.h"
#include "net/status.h"
#include "session/registry.h"
#include "session/session.h"
#include "support/temp_dir.h"

namespace sculpt::session {
namespace {

using namespace std::chrono_literals;

v1::ClientMessage event_message(const std::string& json, std::uint64_t client_seq) {
  v1::ClientMessage m;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, m.mutable_event()).ok()) << json;
  m.set_client_seq(client_seq);
  return m;
}

std::string dab_json(int i) {
  const float lat = 0.3f, lon = 0.05f * static_cast<float>(i);
  const float x = std::cos(lat) * std::cos(lon), y = std::cos(lat) * std::sin(lon),
              z = std::sin(lat);
  char buf[256];
  std::snprintf(buf, sizeof buf,
                R"({"dab":{"point":{"position":{"x":%.6f,"y":%.6f,"z":%.6f},)"
                R"("normal":{"x":%.6f,"y":%.6f,"z":%.6f}},"clientSeq":"%d"}})",
                x, y, z, x, y, z, i + 1);
  return buf;
}

// What a participant received: acks, the replica's chunk checksums, every Presence's flag.
struct Received {
  std::map<std::uint32_t, std::uint64_t> checksums;
  std::uint64_t seq = 0;
  std::size_t acks = 0, errors = 0, deltas = 0;
  std::vector<bool> busy;  // Presence.server_busy, in order
  std::uint32_t busy_lag_ms = 0;

  void put(const v1::ChunkUpdate& u) {
    codec::DecodedChunk decoded;
    std::string error;
    ASSERT_TRUE(codec::decode_chunk(u.draco(), decoded, &error)) << error;
    checksums[u.chunk_id()] = codec::geometry_checksum(decoded);
  }
  void drain(Participant& p) {
    std::vector<v1::ServerMessage> batch;
    while (p.outbox().take(batch, net::wire_code)) {
      for (const v1::ServerMessage& m : batch) {
        if (m.has_snapshot()) {
          checksums.clear();
          for (const auto& c : m.snapshot().chunks()) put(c);
          seq = m.snapshot().seq();
        } else if (m.has_delta()) {
          ++deltas;
          for (const auto& c : m.delta().updates()) put(c);
          for (const std::uint32_t id : m.delta().removed_chunks()) checksums.erase(id);
          seq = m.delta().seq();
        } else if (m.has_ack()) {
          ++acks;
        } else if (m.has_error()) {
          ++errors;
        } else if (m.has_presence()) {
          busy.push_back(m.presence().server_busy());
          if (m.presence().server_busy()) busy_lag_ms = m.presence().lag_ms();
        }
      }
      batch.clear();
    }
  }
};

v1::SessionInfo describe(Session& s) {
  std::promise<v1::SessionInfo> p;
  s.describe([&](v1::SessionInfo info) { p.set_value(std::move(info)); });
  return p.get_future().get();
}

TEST(Overload, AStrandThatFellBehindSaysSoCoalescesAndLosesNothing) {
  test::TempDir dir;
  RegistryOptions options;
  options.store = dir.path().string();
  options.threads = 1;  // so that one blocked task holds the session's strand
  options.tick_hz = 200;
  options.session.busy_lag = 100ms;
  options.session.work.engine_ms_per_second = 1e6;  // not about budgets
  options.session.work.burst_ms = 1e6;
  auto registry = SessionRegistry::open(options, nullptr, nullptr);
  ASSERT_TRUE(registry);
  v1::CreateSessionRequest request;
  request.set_name("overload");
  request.mutable_base()->set_primitive("icosphere:3");
  v1::SessionInfo created;
  ASSERT_TRUE(registry->create(request, &created).is_ok());
  const auto session = registry->find(created.session_id());
  ASSERT_TRUE(session);
  const auto ana = session->join("ana", 0, false);
  Received got;
  describe(*session);
  got.drain(*ana);
  EXPECT_EQ(session->lag_seconds(), 0.0);
  EXPECT_FALSE(session->busy());

  // hold the strand (and the pool's only thread) inside a GetSession's answer
  std::promise<void> release;
  std::promise<void> holding;
  session->describe([&](v1::SessionInfo) {
    holding.set_value();
    release.get_future().wait();
  });
  ASSERT_EQ(holding.get_future().wait_for(10s), std::future_status::ready);
  const int dabs = 60;
  std::uint64_t client_seq = 1000;
  session->submit(
      ana,
      event_message(
          R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":0.15,"strength":0.5,"detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.03}}})",
          client_seq++));
  for (int i = 0; i < dabs; ++i) session->submit(ana, event_message(dab_json(i), client_seq++));
  session->submit(ana, event_message(R"({"end":{}})", client_seq++));
  std::this_thread::sleep_for(300ms);
  // the events wait on a strand that has no thread: the lag shows it
  EXPECT_GE(session->lag_seconds(), 0.3);
  release.set_value();
  // note: a recipient's outbox keeps only the newest Presence, so read while it catches up
  // (it is busy from its first landing to its last: the backlog all arrived 300 ms ago)
  const auto deadline = Clock::now() + 30s;
  while (got.acks < static_cast<std::size_t>(dabs + 2) && Clock::now() < deadline) {
    got.drain(*ana);
    std::this_thread::sleep_for(1ms);
  }

  // the strand caught up; GetSession waits for everything to be published
  const v1::SessionInfo info = describe(*session);
  got.drain(*ana);
  EXPECT_EQ(got.errors, 0u);
  EXPECT_EQ(got.acks, static_cast<std::size_t>(dabs + 2)) << "nothing admitted is dropped";
  EXPECT_EQ(info.seq(), static_cast<std::uint64_t>(dabs + 2));
  EXPECT_EQ(got.seq, info.seq());
  EXPECT_EQ(codec::replica_checksum(got.checksums), info.mirror_checksum());
  // told it was busy (with the lag it was at), then told it is not
  ASSERT_GE(got.busy.size(), 2u);
  EXPECT_NE(std::find(got.busy.begin(), got.busy.end(), true), got.busy.end());
  EXPECT_FALSE(got.busy.back());
  EXPECT_GE(got.busy_lag_ms, 100u);
  // coalesced: fewer deltas than dabs (each of them one flush); how many fewer follows the
  // machine's speed (47 for 60 dabs under the sanitizers on a busy machine)
  EXPECT_LT(got.deltas, static_cast<std::size_t>(dabs));
  EXPECT_EQ(session->lag_seconds(), 0.0);
  EXPECT_FALSE(session->busy());
  // and back at the configured tick
  EXPECT_EQ(session->effective_tick(), std::chrono::duration_cast<Clock::duration>(
                                           std::chrono::duration<double>(1.0 / options.tick_hz)));
}

}  // namespace
}  // namespace sculpt::session
