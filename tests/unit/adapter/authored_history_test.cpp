// Per-author undo and redo (adapter/authored_history.h over engine::SharedHistory): each
// author moves only their own steps; a step whose region others changed since is refused
// naming them, changing nothing; a step apart from the later ones is undone in place, and
// the mesh is then what the others' strokes alone give; redo comes back bit-identically;
// a log without authors keeps the session-wide undo it had. The mesh passes the invariant
// check after every change.

#include "adapter/authored_history.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "adapter/events.h"
#include "engine/mesh/mesh_bytes.h"
#include "engine/mesh/primitives.h"
#include "engine/sculptor.h"
#include "support/sculpt_support.h"

namespace sculpt::adapter {
namespace {

using engine::ErrorCode;
using engine::Sculptor;

v1::StrokeEvent begin_event(float radius = 0.2f) {
  v1::StrokeEvent e;
  v1::BrushSettings* b = e.mutable_begin()->mutable_brush();
  b->set_tool(v1::BRUSH_TOOL_DRAW);
  b->set_radius(radius);
  b->set_strength(0.6f);
  b->set_detail_mode(v1::DETAIL_MODE_CONSTANT);
  b->set_detail_size(0.04f);
  return e;
}

// A dab on the unit sphere in direction (x, y, z).
v1::StrokeEvent dab_event(double x, double y, double z) {
  const double n = std::sqrt(x * x + y * y + z * z);
  v1::StrokeEvent e;
  v1::SurfacePoint* p = e.mutable_dab()->mutable_point();
  for (v1::Vec3* v : {p->mutable_position(), p->mutable_normal()}) {
    v->set_x(static_cast<float>(x / n));
    v->set_y(static_cast<float>(y / n));
    v->set_z(static_cast<float>(z / n));
  }
  return e;
}

v1::StrokeEvent end_event() {
  v1::StrokeEvent e;
  e.mutable_end();
  return e;
}
v1::StrokeEvent undo_event() {
  v1::StrokeEvent e;
  e.mutable_undo();
  return e;
}
v1::StrokeEvent redo_event() {
  v1::StrokeEvent e;
  e.mutable_redo();
  return e;
}

// Regions far apart on the unit sphere: around +z, -z, +x, and one that overlaps +z.
struct Region {
  double x, y, z;
};
constexpr Region kNorth{0, 0, 1}, kSouth{0, 0, -1}, kEast{1, 0, 0}, kNearNorth{0.15, 0, 1};

// Five dabs along a short arc through `r`.
std::vector<v1::StrokeEvent> dabs_at(Region r) {
  std::vector<v1::StrokeEvent> out;
  for (int i = -2; i <= 2; ++i) out.push_back(dab_event(r.x + 0.05 * i, r.y + 0.05 * i, r.z));
  return out;
}

// The live mesh as exact bytes: handles compacted, so two meshes with the same live
// elements in the same order compare equal whatever deleted elements they hold.
std::string live_bytes(const Sculptor& s) {
  return engine::encode_mesh_bytes(s.mesh().export_mesh());
}

class AuthoredHistoryTest : public ::testing::Test {
 protected:
  AuthoredHistoryTest()
      : sculptor_(engine::AdaptiveMesh(engine::make_icosphere(3))),
        history_(sculptor_.options().history_budget_bytes,
                 [](const std::string& author) { return "name of " + author; }) {}

  engine::Status apply(engine::StrokeKey key, const std::string& author, const v1::StrokeEvent& e) {
    const engine::Status s = history_.apply(sculptor_, key, author, e);
    EXPECT_TRUE(test::mesh_is_valid(sculptor_.mesh(), 2, true));
    return s;
  }
  // One whole stroke of `author` (stroke key `key`) at `r`.
  void stroke(engine::StrokeKey key, const std::string& author, Region r) {
    ASSERT_TRUE(apply(key, author, begin_event()).is_ok());
    for (const auto& d : dabs_at(r)) ASSERT_TRUE(apply(key, author, d).is_ok());
    ASSERT_TRUE(apply(key, author, end_event()).is_ok());
  }
  engine::Status undo(const std::string& author) { return apply(99, author, undo_event()); }
  engine::Status redo(const std::string& author) { return apply(99, author, redo_event()); }
  std::uint64_t fp() const { return sculptor_.mesh().fingerprint(); }

  Sculptor sculptor_;
  AuthoredHistory history_;
};

// Alice's stroke, then Bob's far away: Alice's undo takes back hers, not Bob's, and the
// mesh is then exactly what Bob's stroke alone makes of the base; her redo brings back
// the state with both, bit for bit.
TEST_F(AuthoredHistoryTest, UndoTakesBackTheCallersStrokeOutOfOrderWhenApart) {
  stroke(1, "alice", kNorth);
  stroke(2, "bob", kSouth);
  const std::uint64_t both = fp();

  Sculptor bob_alone(engine::AdaptiveMesh(engine::make_icosphere(3)));
  AuthoredHistory h(bob_alone.options().history_budget_bytes);
  ASSERT_TRUE(h.apply(bob_alone, 2, "bob", begin_event()).is_ok());
  for (const auto& d : dabs_at(kSouth)) ASSERT_TRUE(h.apply(bob_alone, 2, "bob", d).is_ok());
  ASSERT_TRUE(h.apply(bob_alone, 2, "bob", end_event()).is_ok());

  ASSERT_TRUE(undo("alice").is_ok());
  EXPECT_EQ(live_bytes(sculptor_), live_bytes(bob_alone))
      << "the mesh after Alice's undo is not Bob's stroke alone";
  EXPECT_EQ(history_.undo_depth("alice"), 0u);
  EXPECT_EQ(history_.undo_depth("bob"), 1u);
  EXPECT_EQ(undo("alice").code(), ErrorCode::kFailedPrecondition) << "nothing left to undo";

  ASSERT_TRUE(redo("alice").is_ok());
  EXPECT_EQ(fp(), both) << "redo in place must give back the mesh with both strokes";
  // and both undo in either order, back to the base's live mesh
  ASSERT_TRUE(undo("alice").is_ok());
  ASSERT_TRUE(undo("bob").is_ok());
  EXPECT_EQ(live_bytes(sculptor_),
            engine::encode_mesh_bytes(
                Sculptor(engine::AdaptiveMesh(engine::make_icosphere(3))).mesh().export_mesh()));
}

// Bob's later stroke overlaps Alice's: her undo is refused naming him, nothing changes;
// once Bob undoes his, hers goes in stack order and the mesh is the base, bit for bit.
TEST_F(AuthoredHistoryTest, UndoOfARegionSomeoneChangedSinceIsRefusedNamingThem) {
  const std::uint64_t base = fp();
  stroke(1, "alice", kNorth);
  stroke(2, "bob", kNearNorth);
  const std::uint64_t both = fp();
  const engine::Status refused = undo("alice");
  EXPECT_EQ(refused.code(), ErrorCode::kFailedPrecondition);
  EXPECT_NE(refused.message().find("name of bob"), std::string::npos) << refused.message();
  EXPECT_NE(refused.message().find("nothing was undone"), std::string::npos) << refused.message();
  EXPECT_EQ(fp(), both) << "a refused undo changed the mesh";
  EXPECT_EQ(history_.undo_depth("alice"), 1u);

  ASSERT_TRUE(undo("bob").is_ok());
  ASSERT_TRUE(undo("alice").is_ok()) << "Bob's change is gone: the region is Alice's again";
  EXPECT_EQ(fp(), base);
}

// Rule: an author's new stroke drops that author's redo; another author's stroke does
// not, and blocks the redo only while it overlaps the region (naming its author).
TEST_F(AuthoredHistoryTest, RedoIsDroppedByOnesOwnNewStrokeOnlyAndBlockedByAnOverlap) {
  stroke(1, "alice", kNorth);
  const std::uint64_t with_alice = fp();
  ASSERT_TRUE(undo("alice").is_ok());
  stroke(2, "bob", kSouth);  // apart: Alice's redo stays
  ASSERT_TRUE(redo("alice").is_ok());
  EXPECT_EQ(history_.redo_depth("alice"), 0u);

  ASSERT_TRUE(undo("alice").is_ok());
  stroke(2, "bob", kNearNorth);  // over Alice's undone region
  const std::uint64_t before_refusal = fp();
  const engine::Status refused = redo("alice");
  EXPECT_EQ(refused.code(), ErrorCode::kFailedPrecondition);
  EXPECT_NE(refused.message().find("name of bob"), std::string::npos) << refused.message();
  EXPECT_EQ(fp(), before_refusal);
  EXPECT_EQ(history_.redo_depth("alice"), 1u) << "a refused redo stays for later";
  ASSERT_TRUE(undo("bob").is_ok());
  ASSERT_TRUE(redo("alice").is_ok()) << "Bob took his overlap back: the redo fits again";

  ASSERT_TRUE(undo("alice").is_ok());
  stroke(1, "alice", kEast);  // her own new stroke
  EXPECT_EQ(history_.redo_depth("alice"), 0u);
  EXPECT_EQ(redo("alice").code(), ErrorCode::kFailedPrecondition);
  (void)with_alice;
}

// Three authors apart, undone in an order none of them stroked in, then redone: every
// step moves in place, the mesh stays valid, and all undone is the base's live mesh.
TEST_F(AuthoredHistoryTest, ThreeAuthorsUndoAndRedoInAnyOrder) {
  const std::string base = live_bytes(sculptor_);
  stroke(1, "alice", kNorth);
  stroke(2, "bob", kSouth);
  stroke(3, "carol", kEast);
  const std::uint64_t all = fp();
  const engine::Status first = undo("alice");
  ASSERT_TRUE(first.is_ok()) << first.message();
  ASSERT_TRUE(undo("carol").is_ok());
  ASSERT_TRUE(undo("bob").is_ok());
  EXPECT_EQ(live_bytes(sculptor_), base);
  ASSERT_TRUE(redo("bob").is_ok());
  ASSERT_TRUE(redo("alice").is_ok());
  ASSERT_TRUE(redo("carol").is_ok());
  EXPECT_EQ(live_bytes(sculptor_), [&] {
    Sculptor s(engine::AdaptiveMesh(engine::make_icosphere(3)));
    AuthoredHistory h(s.options().history_budget_bytes);
    for (auto [key, who, r] : {std::tuple{1, "alice", kNorth}, std::tuple{2, "bob", kSouth},
                               std::tuple{3, "carol", kEast}}) {
      EXPECT_TRUE(h.apply(s, key, who, begin_event()).is_ok());
      for (const auto& d : dabs_at(r)) EXPECT_TRUE(h.apply(s, key, who, d).is_ok());
      EXPECT_TRUE(h.apply(s, key, who, end_event()).is_ok());
    }
    return live_bytes(s);
  }());
  (void)all;
}

// Strokes of two authors open at once are recorded apart: each undoes only their own.
TEST_F(AuthoredHistoryTest, InterleavedStrokesOfTwoAuthorsAreTwoSteps) {
  ASSERT_TRUE(apply(1, "alice", begin_event()).is_ok());
  ASSERT_TRUE(apply(2, "bob", begin_event()).is_ok());
  const auto a = dabs_at(kNorth), b = dabs_at(kSouth);
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_TRUE(apply(1, "alice", a[i]).is_ok());
    ASSERT_TRUE(apply(2, "bob", b[i]).is_ok());
  }
  const engine::Status during = undo("alice");
  EXPECT_EQ(during.code(), ErrorCode::kFailedPrecondition);
  EXPECT_NE(during.message().find("while name of bob is sculpting"), std::string::npos)
      << during.message();
  ASSERT_TRUE(apply(1, "alice", end_event()).is_ok());
  ASSERT_TRUE(apply(2, "bob", end_event()).is_ok());
  EXPECT_EQ(sculptor_.undo_depth(), 0u) << "the Sculptor's own history stays empty";
  EXPECT_EQ(history_.undo_depth("alice"), 1u);
  EXPECT_EQ(history_.undo_depth("bob"), 1u);
  ASSERT_TRUE(undo("alice").is_ok());
  EXPECT_EQ(history_.undo_depth("bob"), 1u);
  ASSERT_TRUE(undo("bob").is_ok());
}

// A log written before authors: every event has the empty author, and the history is the
// Sculptor's session-wide one, bit for bit (overlapping strokes one step, undo the newest).
TEST_F(AuthoredHistoryTest, WithoutAuthorsUndoIsSessionWideAsBefore) {
  Sculptor legacy(engine::AdaptiveMesh(engine::make_icosphere(3)));
  const auto both = [&](engine::StrokeKey key, const v1::StrokeEvent& e) {
    ASSERT_TRUE(apply(key, "", e).is_ok());
    ASSERT_TRUE(adapter::apply_event(legacy, key, e).is_ok());
    ASSERT_EQ(fp(), legacy.mesh().fingerprint());
  };
  for (const auto& [key, r] : {std::pair{1, kNorth}, std::pair{2, kSouth}}) {
    both(key, begin_event());
    for (const auto& d : dabs_at(r)) both(key, d);
    both(key, end_event());
  }
  // overlapping strokes of two keys: one step
  both(1, begin_event());
  both(2, begin_event());
  for (const auto& d : dabs_at(kEast)) {
    both(1, d);
    both(2, dab_event(-1, 0.1, 0));
  }
  both(1, end_event());
  both(2, end_event());
  both(2, undo_event());
  both(1, undo_event());
  both(2, redo_event());
  both(1, undo_event());
  both(1, undo_event());
  EXPECT_EQ(undo("").code(), ErrorCode::kFailedPrecondition);
}

// Seeded random strokes, undos and redos of three authors: the mesh passes the invariant
// check after every event (apply() checks), whatever was refused.
TEST_F(AuthoredHistoryTest, RandomStrokesUndosAndRedosKeepTheMeshValid) {
  for (unsigned seed = 1; seed <= 3; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    std::mt19937 rng(seed);
    const char* authors[] = {"alice", "bob", "carol"};
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int step = 0; step < 24; ++step) {
      const int who = static_cast<int>(rng() % 3);
      const int what = static_cast<int>(rng() % 4);
      if (what < 2) {
        stroke(static_cast<engine::StrokeKey>(who + 1), authors[who],
               Region{u(rng), u(rng), u(rng)});
      } else if (what == 2) {
        (void)undo(authors[who]);
      } else {
        (void)redo(authors[who]);
      }
      if (HasFatalFailure()) return;
    }
  }
}

// The budget: tiny, so steps are dropped oldest first; the newest stays undoable.
TEST(AuthoredHistory, TheBudgetDropsTheOldestSteps) {
  Sculptor s(engine::AdaptiveMesh(engine::make_icosphere(3)));
  AuthoredHistory h(1 << 16);
  for (auto [key, who, r] : {std::tuple{1, "alice", kNorth}, std::tuple{2, "bob", kSouth},
                             std::tuple{1, "alice", kEast}}) {
    ASSERT_TRUE(h.apply(s, key, who, begin_event()).is_ok());
    for (const auto& d : dabs_at(r)) ASSERT_TRUE(h.apply(s, key, who, d).is_ok());
    ASSERT_TRUE(h.apply(s, key, who, end_event()).is_ok());
  }
  EXPECT_EQ(h.undo_depth("alice") + h.undo_depth("bob"), 1u) << "only the newest fits";
  EXPECT_EQ(h.undo_depth("alice"), 1u);
  EXPECT_TRUE(h.apply(s, 9, "alice", undo_event()).is_ok());
  EXPECT_TRUE(test::mesh_is_valid(s.mesh(), 2, true));
}

}  // namespace
}  // namespace sculpt::adapter
