// A store written by an earlier build restores to the mesh that build had: the log's
// LoggedEvent bytes, the base's and the checkpoint's mesh bytes, and the checkpoint rule all
// still mean what they meant (tests/data/store/README.md).

#include <gtest/gtest.h>

#include <filesystem>
#include <future>
#include <optional>
#include <string>
#include <utility>

#include "adapter/events.h"
#include "engine/mesh/mesh_bytes.h"
#include "engine/sculptor.h"
#include "session/registry.h"
#include "store/session_store.h"
#include "support/temp_dir.h"

namespace sculpt::session {
namespace {

namespace fs = std::filesystem;

v1::SessionInfo describe(Session& s) {
  std::promise<v1::SessionInfo> p;
  s.describe([&](v1::SessionInfo info) { p.set_value(std::move(info)); });
  return p.get_future().get();
}

constexpr const char* kSession = "YUgOshA5CEWNv5vx";

// The checkpoint's mesh bytes with the log after it applied by this build's engine: what a
// restore must give (the session is not consulted).
std::uint64_t checkpoint_plus_tail(const std::string& data_dir) {
  std::string error;
  auto store = store::SessionStore::open(data_dir, &error);
  EXPECT_NE(store, nullptr) << error;
  std::optional<store::Checkpoint> checkpoint;
  EXPECT_TRUE(store->latest_checkpoint(kSession, &checkpoint));
  EXPECT_TRUE(checkpoint.has_value());
  engine::TriMesh mesh;
  EXPECT_TRUE(engine::decode_mesh_bytes(checkpoint->payload, mesh).is_ok());
  engine::Sculptor sculptor{engine::AdaptiveMesh(std::move(mesh))};
  EXPECT_TRUE(
      store->read_events(kSession, checkpoint->seq, [&](std::int64_t, std::string_view payload) {
        v1::LoggedEvent logged;
        EXPECT_TRUE(logged.ParseFromArray(payload.data(), static_cast<int>(payload.size())));
        const v1::StrokeEvent& e = logged.event();
        const engine::StrokeKey key = logged.participant_id();
        engine::Status s;
        if (e.has_begin()) {
          engine::BrushSettings brush;
          s = adapter::to_engine(e.begin(), brush);
          if (s) s = sculptor.begin_stroke(brush, key);
        } else if (e.has_dab()) {
          engine::Dab dab;
          s = adapter::to_engine(e.dab(), dab);
          if (s) s = sculptor.dab(dab, nullptr, key);
        } else if (e.has_end()) {
          s = sculptor.end_stroke(key);
        } else if (e.has_undo()) {
          s = sculptor.undo();
        } else if (e.has_redo()) {
          s = sculptor.redo();
        }
        EXPECT_TRUE(s.is_ok()) << s.message();
        return true;
      }));
  return sculptor.mesh().fingerprint();
}

TEST(RestoreCompat, AStoreWrittenByAnEarlierBuildRestoresToTheSameMesh) {
  const test::TempDir dir("sculpt-restore-compat");
  fs::copy_file(fs::path(SCULPT_TEST_DATA_DIR) / "store" / "v1.db", dir.path() / "sculpt.db");

  // the checkpoint is the mesh the writing build had at seq 10, whatever the engine now
  {
    std::string error;
    auto store = store::SessionStore::open(dir.str(), &error);
    ASSERT_NE(store, nullptr) << error;
    std::optional<store::Checkpoint> checkpoint;
    ASSERT_TRUE(store->latest_checkpoint(kSession, &checkpoint));
    ASSERT_TRUE(checkpoint.has_value());
    EXPECT_EQ(checkpoint->seq, 10);
    engine::TriMesh mesh;
    ASSERT_TRUE(engine::decode_mesh_bytes(checkpoint->payload, mesh).is_ok());
    EXPECT_EQ(mesh.n_faces(), 2452u);
    // `sculpt-server replay --base icosphere:2 --checkpoint-every 10` of v1.jsonl's first 10
    // events, by the writing build (2e8c0fb)
    EXPECT_EQ(engine::AdaptiveMesh(std::move(mesh)).fingerprint(), 0xbc920e789d432844u);
  }
  const std::uint64_t expected = checkpoint_plus_tail(dir.str());

  RegistryOptions o;
  o.store = dir.str();
  o.threads = 1;
  o.session.checkpoint_every = 10;  // as it was written: the checkpoints fall where they fell
  std::string error;
  auto registry = SessionRegistry::open(o, nullptr, &error);
  ASSERT_NE(registry, nullptr) << error;
  auto session = registry->find(kSession);
  ASSERT_NE(session, nullptr);
  const v1::SessionInfo info = describe(*session);
  EXPECT_EQ(info.seq(), 18u);
  // note: the log after the checkpoint replays with this build's engine, so the mesh follows
  // the engine there (the writing build, 2e8c0fb, had 3942 faces, 03dfb60ca6e80e74)
  EXPECT_EQ(info.mesh_fingerprint(), expected);
}

}  // namespace
}  // namespace sculpt::session
