// A store written by an earlier build restores to the mesh that build had: the log's
// LoggedEvent bytes, the base's and the checkpoint's mesh bytes, and the checkpoint rule all
// still mean what they meant (tests/data/store/README.md).

#include <gtest/gtest.h>

#include <filesystem>
#include <future>
#include <string>
#include <utility>

#include "session/registry.h"
#include "support/temp_dir.h"

namespace sculpt::session {
namespace {

namespace fs = std::filesystem;

v1::SessionInfo describe(Session& s) {
  std::promise<v1::SessionInfo> p;
  s.describe([&](v1::SessionInfo info) { p.set_value(std::move(info)); });
  return p.get_future().get();
}

TEST(RestoreCompat, AStoreWrittenByAnEarlierBuildRestoresToTheSameMesh) {
  const test::TempDir dir("sculpt-restore-compat");
  fs::copy_file(fs::path(SCULPT_TEST_DATA_DIR) / "store" / "v1.db", dir.path() / "sculpt.db");
  RegistryOptions o;
  o.data_dir = dir.str();
  o.threads = 1;
  o.session.snapshot_every = 10;  // as it was written: the checkpoints fall where they fell
  std::string error;
  auto registry = SessionRegistry::open(o, nullptr, &error);
  ASSERT_NE(registry, nullptr) << error;
  auto session = registry->find("YUgOshA5CEWNv5vx");
  ASSERT_NE(session, nullptr);
  const v1::SessionInfo info = describe(*session);
  EXPECT_EQ(info.seq(), 18u);
  EXPECT_EQ(info.faces(), 3942u);
  // what the writing server reported (sculpt-client info), before and after its restart
  EXPECT_EQ(info.mesh_fingerprint(), 0x03dfb60ca6e80e74u);
}

}  // namespace
}  // namespace sculpt::session
