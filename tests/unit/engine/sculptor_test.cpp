// Strokes through the whole pipeline: the level of detail under the brush, invariants after
// every dab on awkward meshes, determinism, undo/redo exactness, untouched faces, bad input.

#include "engine/sculptor.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <random>

#include "engine/mesh/geometry.h"
#include "engine/mesh/mesh_io.h"
#include "engine/mesh/primitives.h"
#include "engine/mesh/surface_quality.h"
#include "engine/ops/sculpt.h"
#include "support/sculpt_support.h"

namespace sculpt::engine {
namespace {

using test::mesh_is_valid;
using test::point_dab;
using test::run_standard_stroke;
using test::standard_brush;
using test::standard_dab;

std::vector<BrushSphere> standard_spheres() {
  std::vector<BrushSphere> s;
  for (int i = 0; i < 128; ++i) s.push_back({standard_dab(i).position, 0.1f});
  return s;
}

TEST(Sculptor, StandardStrokeMeetsTheDetailSizeEverywhereUnderIt) {
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  run_standard_stroke(s);
  EXPECT_LE(test::max_incircle_ratio(s.mesh(), standard_spheres(), 0.01f), 1.0001f);
  EXPECT_GT(s.mesh().n_live_faces(), 10000u);
  EXPECT_TRUE(mesh_is_valid(s.mesh(), 2, true));
  // a Draw stroke raises the surface along the path: the top is now above the unit sphere
  const auto hit = s.mesh().pick(Vec3(0, 0, 3), Vec3(0, 0, -1));
  ASSERT_TRUE(hit.has_value());
  EXPECT_GT(hit->point[2], 1.01f);
}

TEST(Sculptor, RepeatedPassesKeepAStableDensity) {
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  std::vector<std::size_t> faces;
  for (int pass = 0; pass < 3; ++pass) {
    run_standard_stroke(s);
    faces.push_back(s.mesh().n_live_faces());
  }
  // the bump grows a little with each pass; the face count may follow its area, no more
  EXPECT_LT(static_cast<double>(faces[2]), faces[0] * 1.25);
  EXPECT_TRUE(mesh_is_valid(s.mesh(), 2, true));
}

TEST(Sculptor, SameEventsGiveBitIdenticalMeshes) {
  auto run = [] {
    Sculptor s{AdaptiveMesh(make_icosphere(3))};
    run_standard_stroke(s);
    BrushSettings b = standard_brush();
    b.tool = BrushTool::kCrease;
    b.mirror[0] = true;
    EXPECT_TRUE(s.begin_stroke(b).is_ok());
    for (int i = 0; i < 40; ++i)
      EXPECT_TRUE(s.dab(point_dab(Vec3(0.6f, 0.0f, 0.8f), Vec3(0.6f, 0.0f, 0.8f))).is_ok());
    EXPECT_TRUE(s.end_stroke().is_ok());
    EXPECT_TRUE(s.undo().is_ok());
    EXPECT_TRUE(s.redo().is_ok());
    return s.mesh().fingerprint();
  };
  EXPECT_EQ(run(), run());
}

TEST(Sculptor, TheChunkSizeDoesNotChangeTheSculptedMesh) {
  // chunks are the unit of dirtiness and encoding, not of geometry: the same stroke on
  // the default chunks and on 4x bigger ones gives the same mesh, bit for bit (the
  // fingerprint hashes chunk ids too, so compare the exported mesh's bytes)
  auto run = [](ChunkOptions chunks) {
    Sculptor s{AdaptiveMesh(make_icosphere(3), chunks)};
    run_standard_stroke(s);
    std::string bytes;
    EXPECT_TRUE(write_mesh_data(s.mesh().export_mesh(), MeshFormat::kPly, bytes).is_ok());
    return bytes;
  };
  const std::string small = run(ChunkOptions{});
  const std::string big = run(ChunkOptions{2048, 256});
  EXPECT_GT(small.size(), 100'000u);
  EXPECT_TRUE(small == big) << "the meshes differ";
}

TEST(Sculptor, UndoRedoRestoreBitIdentically) {
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  const auto base = s.mesh().fingerprint();
  run_standard_stroke(s);
  const auto one = s.mesh().fingerprint();
  BrushSettings b = standard_brush();
  b.tool = BrushTool::kSnakeHook;
  b.radius_world = 0.2f;
  ASSERT_TRUE(s.begin_stroke(b).is_ok());
  for (int i = 0; i < 30; ++i) {
    const Vec3 p(0.0f, 0.0f, 1.0f + 0.02f * static_cast<float>(i));
    ASSERT_TRUE(s.dab(point_dab(p, Vec3(0, 0, 1))).is_ok());
  }
  ASSERT_TRUE(s.end_stroke().is_ok());
  const auto two = s.mesh().fingerprint();
  ASSERT_NE(one, two);
  ASSERT_EQ(s.undo_depth(), 2u);
  ASSERT_TRUE(s.undo().is_ok());
  EXPECT_EQ(s.mesh().fingerprint(), one);
  ASSERT_TRUE(s.undo().is_ok());
  EXPECT_EQ(s.mesh().fingerprint(), base);
  EXPECT_FALSE(s.undo().is_ok());
  ASSERT_TRUE(s.redo().is_ok());
  EXPECT_EQ(s.mesh().fingerprint(), one);
  ASSERT_TRUE(s.redo().is_ok());
  EXPECT_EQ(s.mesh().fingerprint(), two);
  EXPECT_TRUE(mesh_is_valid(s.mesh(), 2, true));
  // a new stroke after an undo drops the redo step
  ASSERT_TRUE(s.undo().is_ok());
  run_standard_stroke(s);
  EXPECT_EQ(s.redo_depth(), 0u);
}

// Two participants stroke at once: a Draw on top and a Grab on the side, dabs interleaved.
// Both apply, the mesh stays valid after every dab, the overlapping strokes form one undo
// step that restores the base exactly, and the same interleaving is deterministic.
TEST(Sculptor, OverlappingStrokesOfTwoKeysShareOneUndoStep) {
  auto run = [](Sculptor& s) {
    BrushSettings grab = standard_brush();
    grab.tool = BrushTool::kGrab;
    grab.radius_world = 0.3f;
    ASSERT_TRUE(s.begin_stroke(standard_brush(), 1).is_ok());
    ASSERT_TRUE(s.begin_stroke(grab, 2).is_ok());
    EXPECT_FALSE(s.begin_stroke(grab, 2).is_ok());  // key 2 is already open
    for (int i = 0; i < 40; ++i) {
      ASSERT_TRUE(s.dab(standard_dab(i), nullptr, 1).is_ok());
      const Vec3 p(1.0f + 0.005f * static_cast<float>(i), 0.0f, 0.0f);
      ASSERT_TRUE(s.dab(point_dab(p, Vec3(1, 0, 0)), nullptr, 2).is_ok());
      ASSERT_TRUE(mesh_is_valid(s.mesh(), 2, true)) << "after dab pair " << i;
    }
    ASSERT_TRUE(s.end_stroke(1).is_ok());
    EXPECT_TRUE(s.in_stroke());
    EXPECT_FALSE(s.undo().is_ok());  // key 2 is still open
    EXPECT_EQ(s.open_strokes(), std::vector<StrokeKey>{2});
    ASSERT_TRUE(s.end_stroke(2).is_ok());
    EXPECT_FALSE(s.in_stroke());
  };
  Sculptor a{AdaptiveMesh(make_icosphere(3))};
  const auto base = a.mesh().fingerprint();
  run(a);
  EXPECT_TRUE(mesh_is_valid(a.mesh(), 2, true));
  // the grab moved the side outward; the draw raised the top
  const auto side = a.mesh().pick(Vec3(3, 0, 0), Vec3(-1, 0, 0));
  ASSERT_TRUE(side.has_value());
  EXPECT_GT(side->point[0], 1.05f);
  Sculptor b{AdaptiveMesh(make_icosphere(3))};
  run(b);
  EXPECT_EQ(a.mesh().fingerprint(), b.mesh().fingerprint());
  EXPECT_EQ(a.undo_depth(), 1u);
  const auto stroked = a.mesh().fingerprint();
  ASSERT_TRUE(a.undo().is_ok());
  EXPECT_EQ(a.mesh().fingerprint(), base);
  ASSERT_TRUE(a.redo().is_ok());
  EXPECT_EQ(a.mesh().fingerprint(), stroked);
  EXPECT_FALSE(a.dab(standard_dab(0), nullptr, 1).is_ok());  // key 1 was ended
  EXPECT_FALSE(a.end_stroke(7).is_ok());
}

// rebase() reaches exactly the state a restart from the mesh bytes reaches, and the
// mesh is the same surface: same face count, same exported positions.
TEST(Sculptor, RebaseIsTheStateARestartFromItsBytesReaches) {
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  run_standard_stroke(s);
  const TriMesh before = s.mesh().export_mesh();
  ASSERT_TRUE(s.begin_stroke(standard_brush(), 4).is_ok());
  EXPECT_FALSE(s.rebase().is_ok());  // not while a stroke is open
  ASSERT_TRUE(s.end_stroke(4).is_ok());
  std::string bytes;
  ASSERT_TRUE(s.rebase(&bytes).is_ok());
  EXPECT_EQ(s.undo_depth(), 0u);
  EXPECT_EQ(s.mesh().n_deleted_faces(), 0u);
  TriMesh restarted;
  ASSERT_TRUE(decode_mesh_bytes(bytes, restarted).is_ok());
  EXPECT_EQ(AdaptiveMesh(std::move(restarted)).fingerprint(), s.mesh().fingerprint());
  const TriMesh after = s.mesh().export_mesh();
  ASSERT_EQ(after.n_vertices(), before.n_vertices());
  ASSERT_EQ(after.n_faces(), before.n_faces());
  for (auto v : after.vertices()) EXPECT_EQ(after.point(v), before.point(v));
  // and it goes on sculpting like the restarted one
  Sculptor r{[&] {
    TriMesh t;
    EXPECT_TRUE(decode_mesh_bytes(bytes, t).is_ok());
    return AdaptiveMesh(std::move(t));
  }()};
  run_standard_stroke(s);
  run_standard_stroke(r);
  EXPECT_EQ(s.mesh().fingerprint(), r.mesh().fingerprint());
  EXPECT_TRUE(mesh_is_valid(s.mesh(), 2, true));
}

TEST(Sculptor, HistoryBudgetDropsTheOldestStrokes) {
  SculptorOptions o;
  o.history_budget_bytes = 1;  // everything but the newest stroke is over budget
  Sculptor s{AdaptiveMesh(make_icosphere(3)), o};
  run_standard_stroke(s);
  run_standard_stroke(s);
  EXPECT_EQ(s.undo_depth(), 1u);
}

// Faces no brush sphere (plus one closure ring) comes near are bit-identical afterwards.
TEST(Sculptor, FacesOutsideEveryDomainAreUntouched) {
  Sculptor s{AdaptiveMesh(make_icosphere(5))};
  const TriMesh before = s.mesh().mesh();
  run_standard_stroke(s);
  std::size_t checked = 0;
  for (auto f : before.faces()) {
    bool far = true;
    for (auto v : before.fv_range(f))
      for (int i = 0; i < 128 && far; i += 4)
        far = (before.point(v) - standard_dab(i).position).norm() > 0.25f;
    if (!far) continue;
    ++checked;
    ASSERT_FALSE(s.mesh().mesh().status(f).deleted());
    auto a = before.cfv_begin(f);
    auto b = s.mesh().mesh().cfv_begin(f);
    for (int i = 0; i < 3; ++i, ++a, ++b) {
      ASSERT_EQ(*a, *b);
      ASSERT_EQ(before.point(*a), s.mesh().mesh().point(*b));
    }
  }
  EXPECT_GT(checked, 15000u);
}

TEST(Sculptor, InvertIsRefusedWhereItHasNoMeaning) {
  // Grab and Snake Hook follow the cursor: an inverted one is refused and opens nothing
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  const std::uint64_t before = s.mesh().fingerprint();
  for (const BrushTool tool : {BrushTool::kGrab, BrushTool::kSnakeHook}) {
    BrushSettings b = standard_brush();
    b.tool = tool;
    b.invert = true;
    const Status st = s.begin_stroke(b);
    EXPECT_EQ(st.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(st.message().find("invert is not defined"), std::string::npos) << st.message();
    EXPECT_FALSE(s.in_stroke());
    b.invert = false;
    ASSERT_TRUE(s.begin_stroke(b).is_ok());
    ASSERT_TRUE(s.end_stroke().is_ok());
  }
  EXPECT_EQ(s.mesh().fingerprint(), before);
}

TEST(Sculptor, DetailModesResolveToTheSameWorldSize) {
  auto run = [](DetailMode mode, float size, float pixel) {
    Sculptor s{AdaptiveMesh(make_icosphere(3))};
    BrushSettings b = standard_brush();
    b.detail_mode = mode;
    b.detail_size = size;
    EXPECT_TRUE(s.begin_stroke(b).is_ok());
    for (int i = 50; i < 70; ++i) {
      Dab d = standard_dab(i);
      d.pixel_size_world = pixel;
      EXPECT_TRUE(s.dab(d).is_ok());
    }
    EXPECT_TRUE(s.end_stroke().is_ok());
    return s.mesh().fingerprint();
  };
  const auto constant = run(DetailMode::kConstant, 0.01f, 0.0f);
  EXPECT_EQ(run(DetailMode::kRelative, 8.0f, 0.00125f), constant);   // 8 px of 1.25e-3
  EXPECT_EQ(run(DetailMode::kBrushRelative, 0.1f, 0.0f), constant);  // 0.1 of radius 0.1
  EXPECT_NE(run(DetailMode::kConstant, 0.02f, 0.0f), constant);
}

TEST(Sculptor, MirrorSymmetryRefinesBothSides) {
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  BrushSettings b = standard_brush();
  b.mirror[0] = true;
  ASSERT_TRUE(s.begin_stroke(b).is_ok());
  const Vec3 p(0.6f, 0.0f, 0.8f);
  DabResult r;
  ASSERT_TRUE(s.dab(point_dab(p, p), &r).is_ok());
  ASSERT_TRUE(s.end_stroke().is_ok());
  ASSERT_EQ(r.spheres.size(), 2u);
  EXPECT_EQ(r.spheres[1].center, Vec3(-0.6f, 0.0f, 0.8f));
  EXPECT_LE(test::max_incircle_ratio(s.mesh(), r.spheres, 0.01f), 1.0001f);
}

TEST(Sculptor, RayDabsPickTheMesh) {
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  const auto base = s.mesh().fingerprint();
  ASSERT_TRUE(s.begin_stroke(standard_brush()).is_ok());
  Dab miss;
  miss.kind = Dab::Kind::kRay;
  miss.position = Vec3(0, 0, 3);
  miss.direction = Vec3(0, 0, 1);
  DabResult r;
  ASSERT_TRUE(s.dab(miss, &r).is_ok());
  EXPECT_FALSE(r.applied);
  EXPECT_EQ(s.mesh().fingerprint(), base);
  Dab hit = miss;
  hit.direction = Vec3(0, 0, -1);
  ASSERT_TRUE(s.dab(hit, &r).is_ok());
  EXPECT_TRUE(r.applied);
  ASSERT_EQ(r.spheres.size(), 1u);
  EXPECT_NEAR(r.spheres[0].center[2], 1.0f, 0.01f);
  ASSERT_TRUE(s.end_stroke().is_ok());
  EXPECT_NE(s.mesh().fingerprint(), base);
}

TEST(Sculptor, GrabMovesTheRegionAndRefinesItDuringTheStroke) {
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  BrushSettings b = standard_brush();
  b.tool = BrushTool::kGrab;
  b.radius_world = 0.3f;
  b.strength = 1.0f;
  b.detail_size = 0.03f;
  ASSERT_TRUE(s.begin_stroke(b).is_ok());
  for (int i = 0; i <= 10; ++i) {
    const Vec3 p(0.0f, 0.0f, 1.0f + 0.03f * static_cast<float>(i));
    ASSERT_TRUE(s.dab(point_dab(p, Vec3(0, 0, 1))).is_ok());
  }
  // the region is refined as it stretches, dab by dab, not only when the stroke ends
  EXPECT_GT(s.mesh().n_live_faces(), 1280u);
  ASSERT_TRUE(s.end_stroke().is_ok());
  const auto hit = s.mesh().pick(Vec3(0, 0, 3), Vec3(0, 0, -1));
  ASSERT_TRUE(hit.has_value());
  EXPECT_GT(hit->point[2], 1.2f);
  EXPECT_TRUE(mesh_is_valid(s.mesh(), 2, true));
}

// The surface a person sees: bends and intersections over the whole mesh.
SurfaceReport surface_of(const AdaptiveMesh& mesh) {
  SurfaceOptions o;
  o.check_intersections = true;
  return measure_surface(mesh.mesh(), nullptr, o);
}

// A Draw dab moving the surface by a whole detail size (radius 0.2, strength 0.5: 0.01 at
// the centre, detail 0.01) is a smooth displacement field: the surface stays smooth. A fold
// guard that checked vertex by vertex against half-moved neighbours refused such steps
// piecewise and tore the groove (534 edges over 30 degrees after 4 dabs, 9,294 after 64).
TEST(Sculptor, DrawStepsOfTheDetailSizeLeaveASmoothSurface) {
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  BrushSettings b = standard_brush();
  b.radius_world = 0.2f;
  ASSERT_TRUE(s.begin_stroke(b).is_ok());
  for (int i = 0; i < 16; ++i) {
    const float a = 0.04f * static_cast<float>(i - 8);
    const Vec3 p(std::sin(a), 0.0f, std::cos(a));
    ASSERT_TRUE(s.dab(point_dab(p, p)).is_ok());
    const SurfaceReport r = surface_of(s.mesh());
    ASSERT_EQ(r.bends_over_30, 0u) << "dab " << i << ", max bend " << r.max_bend_deg;
    ASSERT_EQ(r.intersecting_pairs, 0u) << "dab " << i;
  }
  ASSERT_TRUE(s.end_stroke().is_ok());
  EXPECT_TRUE(mesh_is_valid(s.mesh(), 2, true));
}

// A small dab on one of a cube's 12 big triangles: refinement splits faces far beyond the
// brush (the closure of a face 60 times the brush), but moves nothing away from the cube's
// surface there and no vertex farther than the radius from the dab. Relaxation used to slide
// the corners and edges tangentially (rounding the whole cube by 0.13).
TEST(Sculptor, AFirstDabOnACoarseBaseRaisesTheSurfaceUnderItsCentre) {
  // icosphere:1's faces are about 6 detail sizes across; the dab lands on a face's centre,
  // where no vertex is. Refined first, the surface there rises; moved first, the face's
  // three corners carried the dab and the centre ended 0.02 lower than it was.
  // note: it reaches about a third of the full height (0.009 of 0.03), not all of it: on a
  // base this coarse one dab's refinement does not reach the detail under the centre
  Sculptor s{AdaptiveMesh(make_icosphere(1))};
  const TriMesh& m = s.mesh().mesh();
  const engine::FacePoints f = face_points(m, *m.faces_begin());
  Vec3 centre = (f.p[0] + f.p[1] + f.p[2]) / 3.0f;
  centre.normalize();
  BrushSettings b = standard_brush();
  b.radius_world = 0.3f;
  b.detail_size = 0.05f;
  b.strength = 1.0f;
  ASSERT_TRUE(s.begin_stroke(b).is_ok());
  const auto before = s.mesh().pick(centre * 2.0f, -centre);
  ASSERT_TRUE(before.has_value());
  ASSERT_TRUE(s.dab(point_dab(before->point, centre)).is_ok());
  ASSERT_TRUE(s.end_stroke().is_ok());
  const auto after = s.mesh().pick(centre * 2.0f, -centre);
  ASSERT_TRUE(after.has_value());
  const float raised = after->point.norm() - before->point.norm();
  const float full = kDrawDepth * b.radius_world * b.strength;
  EXPECT_GT(raised, 0.2f * full) << "raised " << raised << " of " << full;
  EXPECT_LT(raised, 1.05f * full);
  EXPECT_TRUE(mesh_is_valid(s.mesh(), 2, true));
}

TEST(Sculptor, SmallDabOnACubeMovesNothingBeyondTheBrush) {
  const TriMesh cube = make_cube(1.0f, Vec3(0.0f));
  Sculptor s{AdaptiveMesh(cube)};
  BrushSettings b = standard_brush();
  b.radius_world = 0.03f;
  const Vec3 c(-0.2f, 0.1f, 1.0f);
  ASSERT_TRUE(s.begin_stroke(b).is_ok());
  for (int i = 0; i < 8; ++i)
    ASSERT_TRUE(
        s.dab(point_dab(c + Vec3(0.02f * static_cast<float>(i), 0, 0), Vec3(0, 0, 1))).is_ok());
  ASSERT_TRUE(s.end_stroke().is_ok());
  const TriMesh& m = s.mesh().mesh();
  EXPECT_GT(m.n_vertices(), cube.n_vertices());  // it did refine
  const float reach = b.radius_world + 0.02f * 7.0f;
  for (const VertexHandle v : m.vertices()) {
    const Vec3 p = m.point(v);
    const bool near_stroke = (p - c).norm() < reach + b.radius_world;
    if (static_cast<std::size_t>(v.idx()) < cube.n_vertices()) {
      EXPECT_EQ(p, cube.point(v)) << "corner " << v.idx();
      continue;
    }
    if (near_stroke) continue;
    // a vertex refinement added away from the brush lies on the cube's surface
    const float on_face = std::max({std::abs(p[0]), std::abs(p[1]), std::abs(p[2])});
    EXPECT_NEAR(on_face, 1.0f, 1e-6f) << "vertex " << v.idx();
  }
  EXPECT_TRUE(mesh_is_valid(s.mesh(), 2, true));
}

// Snake Hook asked to pull 1.6 units straight out of the sphere: the core follows the
// cursor, so the tip gets there (it stalled at 0.16 when the tip lagged out of the ball),
// refined on the way, without intersections.
TEST(Sculptor, SnakeHookPullsATentacleAsFarAsTheStrokeGoes) {
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  BrushSettings b = standard_brush();
  b.tool = BrushTool::kSnakeHook;
  ASSERT_TRUE(s.begin_stroke(b).is_ok());
  for (int i = 0; i <= 60; ++i) {
    const Vec3 p(0.0f, 0.0f, 1.0f + 1.6f * static_cast<float>(i) / 60.0f);
    ASSERT_TRUE(s.dab(point_dab(p, Vec3(0, 0, 1))).is_ok());
  }
  ASSERT_TRUE(s.end_stroke().is_ok());
  float tip = 0.0f;
  for (const VertexHandle v : s.mesh().mesh().vertices())
    tip = std::max(tip, s.mesh().mesh().point(v)[2]);
  EXPECT_GT(tip, 2.4f);
  EXPECT_EQ(surface_of(s.mesh()).intersecting_pairs, 0u);
  EXPECT_TRUE(mesh_is_valid(s.mesh(), 2, true));
}

// Grab dragged 7 radii over 40 dabs along the top of the sphere: the grabbed core follows
// the cursor to the end, every face it moved is refined to the detail size, and nothing
// folds or passes through the surface. (Grab's fixed weights fold the leading side past
// r / 1.5; the drag is stepped and the region recaptured, so each step is one-to-one.)
TEST(Sculptor, GrabFollowsALongDragRefinedWithoutFolds) {
  const TriMesh base = make_icosphere(3);
  Sculptor s{AdaptiveMesh(base)};
  BrushSettings b = standard_brush();
  b.tool = BrushTool::kGrab;
  ASSERT_TRUE(s.begin_stroke(b).is_ok());
  for (int i = 0; i <= 40; ++i) {
    const Vec3 p(0.7f * static_cast<float>(i) / 40.0f, 0.0f, 1.0f);
    ASSERT_TRUE(s.dab(point_dab(p, Vec3(0, 0, 1))).is_ok());
  }
  ASSERT_TRUE(s.end_stroke().is_ok());
  const TriMesh& m = s.mesh().mesh();
  float reach = 0.0f;
  for (const VertexHandle v : m.vertices())
    if (std::abs(m.point(v)[1]) < 0.05f && m.point(v)[2] > 0.9f)
      reach = std::max(reach, m.point(v)[0]);
  EXPECT_GT(reach, 0.69f);
  // every face the grab moved (a base vertex carried along the drag, +x, by more than the
  // detail size, or a vertex refinement made that lies off the base sphere by more than that)
  // is within the detail size; relaxation slides coarse vertices of the closure ring a little
  // along the surface, which is not the grab's doing
  const float threshold = incircle_threshold(b.detail_size);
  float worst = 0.0f;
  for (const FaceHandle f : m.faces()) {
    bool moved = false;
    for (const VertexHandle v : m.fv_range(f)) {
      const Vec3 p = m.point(v);
      moved = moved || (static_cast<std::size_t>(v.idx()) < base.n_vertices()
                            ? p[0] - base.point(v)[0] > b.detail_size
                            : std::abs(p.norm() - 1.0f) > b.detail_size);
    }
    if (!moved) continue;
    const FacePoints p = face_points(m, f);
    const float ratio = incircle_radius(p.p[0], p.p[1], p.p[2]) / threshold;
    worst = std::max(worst, ratio);
  }
  EXPECT_LE(worst, 1.001f);
  EXPECT_EQ(surface_of(s.mesh()).intersecting_pairs, 0u);
  EXPECT_TRUE(mesh_is_valid(s.mesh(), 2, true));
}

TEST(Sculptor, BadInputIsRejectedAndChangesNothing) {
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  const auto base = s.mesh().fingerprint();
  EXPECT_EQ(s.dab(standard_dab(0)).code(), ErrorCode::kFailedPrecondition);
  EXPECT_EQ(s.end_stroke().code(), ErrorCode::kFailedPrecondition);
  BrushSettings b = standard_brush();
  for (float radius : {std::nanf(""), -1.0f, 0.0f, INFINITY, 1e6f}) {
    b.radius_world = radius;
    EXPECT_EQ(s.begin_stroke(b).code(), ErrorCode::kInvalidArgument) << radius;
  }
  b = standard_brush();
  b.strength = 2.0f;
  EXPECT_EQ(s.begin_stroke(b).code(), ErrorCode::kInvalidArgument);
  b = standard_brush();
  b.detail_size = 1e-7f;
  EXPECT_EQ(s.begin_stroke(b).code(), ErrorCode::kInvalidArgument);
  b.tool = static_cast<BrushTool>(42);
  EXPECT_EQ(s.begin_stroke(b).code(), ErrorCode::kInvalidArgument);
  ASSERT_TRUE(s.begin_stroke(standard_brush()).is_ok());
  EXPECT_EQ(s.begin_stroke(standard_brush()).code(), ErrorCode::kFailedPrecondition);
  Dab d = standard_dab(0);
  d.position[0] = std::nanf("");
  EXPECT_EQ(s.dab(d).code(), ErrorCode::kInvalidArgument);
  d = standard_dab(0);
  d.direction = Vec3(0.0f);
  EXPECT_EQ(s.dab(d).code(), ErrorCode::kInvalidArgument);
  d = standard_dab(0);
  d.pressure = -0.5f;
  EXPECT_EQ(s.dab(d).code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(s.undo().code(), ErrorCode::kFailedPrecondition);
  ASSERT_TRUE(s.end_stroke().is_ok());
  EXPECT_EQ(s.mesh().fingerprint(), base);
  EXPECT_EQ(s.undo_depth(), 0u);  // an empty stroke is no undo step
}

// Seeded random dabs, every tool, radius and detail, on the awkward shelf; the invariant
// check runs after every dab. SCULPT_RANDOM_DABS scales the count (default 1000 each);
// SCULPT_RANDOM_SEED explores other seeds.
struct Shape {
  const char* name;
  TriMesh (*make)();
  long euler;
  bool closed;
};

class RandomStrokes : public ::testing::TestWithParam<Shape> {};

int max_valence(const TriMesh& m) {
  int most = 0;
  for (auto v : m.vertices())
    if (!m.status(v).deleted()) most = std::max(most, static_cast<int>(m.valence(v)));
  return most;
}

// Like a scan: icosphere:4 with every vertex moved by up to a fifth of an edge along the
// surface and 2% of the radius across it (seeded), so no two triangles are alike.
TriMesh make_scanned_like() {
  TriMesh m = make_icosphere(4);
  std::mt19937 rng(99);
  std::uniform_real_distribution<float> jitter(-1.0f, 1.0f);
  const float edge = 0.08f;  // icosphere:4's edge is about 0.077
  for (auto v : m.vertices()) {
    Vec3 p = m.point(v);
    p += Vec3(jitter(rng), jitter(rng), jitter(rng)) * (edge / 5.0f);
    p.normalize();
    m.set_point(v, p * (1.0f + 0.02f * jitter(rng)));
  }
  return m;
}

std::string shape_name(const ::testing::TestParamInfo<Shape>& p) { return p.param.name; }

TEST_P(RandomStrokes, InvariantsHoldAfterEveryDab) {
  const Shape& shape = GetParam();
  int dabs = 1000;
  if (const char* env = std::getenv("SCULPT_RANDOM_DABS")) dabs = std::atoi(env);
  unsigned seed = 12345u + static_cast<unsigned>(shape.euler + 7);
  if (const char* env = std::getenv("SCULPT_RANDOM_SEED"))
    seed = static_cast<unsigned>(std::atoi(env));
  SCOPED_TRACE(std::string(shape.name) + " seed " + std::to_string(seed));
  std::mt19937 rng(seed);
  Sculptor s{AdaptiveMesh(shape.make())};
  std::uniform_int_distribution<int> tool(0, kBrushToolCount - 1), len(5, 40);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  int done = 0;
  while (done < dabs) {
    BrushSettings b;
    b.tool = static_cast<BrushTool>(tool(rng));
    b.radius_world = 0.05f + 0.25f * unit(rng);
    b.strength = unit(rng);
    b.invert = unit(rng) < 0.3f && b.tool != BrushTool::kGrab && b.tool != BrushTool::kSnakeHook;
    b.detail_mode = DetailMode::kBrushRelative;
    b.detail_size = 0.08f + 0.3f * unit(rng);
    b.mirror[0] = unit(rng) < 0.2f;
    ASSERT_TRUE(s.begin_stroke(b).is_ok());
    test::SurfaceSample p = test::random_surface_point(s.mesh(), rng);
    const int n = len(rng);
    for (int i = 0; i < n && done < dabs; ++i, ++done) {
      ASSERT_TRUE(s.dab(point_dab(p.point, p.normal, 0.3f + 0.7f * unit(rng))).is_ok());
      ASSERT_TRUE(mesh_is_valid(s.mesh(), shape.euler, shape.closed)) << "dab " << done;
      // walk along the surface: the next dab a fraction of the radius away
      const test::SurfaceSample q = test::random_surface_point(s.mesh(), rng);
      Vec3 step = q.point - p.point;
      const float l = step.norm();
      if (l > 0.0f) p.point += step * (0.3f * b.radius_world / l);
      if (const auto hit = s.mesh().pick(p.point + p.normal * 0.5f, -p.normal)) {
        p.point = hit->point;
        p.normal = hit->normal;
      }
    }
    ASSERT_TRUE(s.end_stroke().is_ok());
    ASSERT_TRUE(mesh_is_valid(s.mesh(), shape.euler, shape.closed)) << "after stroke";
    ASSERT_EQ(surface_of(s.mesh()).intersecting_pairs, 0u) << "tool " << int(b.tool);
    ASSERT_LE(max_valence(s.mesh().mesh()), 9) << "tool " << int(b.tool);
    if (unit(rng) < 0.1f) {
      ASSERT_TRUE(s.undo().is_ok());
      ASSERT_TRUE(mesh_is_valid(s.mesh(), shape.euler, shape.closed)) << "after undo";
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    Shelf, RandomStrokes,
    ::testing::Values(Shape{"icosphere", [] { return make_icosphere(3); }, 2, true},
                      Shape{"torus", [] { return make_torus(48, 16, 1.0f, 0.35f); }, 0, true},
                      Shape{"plane", [] { return make_plane(24, 24, 2.0f, 2.0f); }, 1, false},
                      Shape{"cube", [] { return make_cube(1.0f); }, 2, true},
                      Shape{"scanned", make_scanned_like, 2, true}),
    shape_name);

}  // namespace
}  // namespace sculpt::engine
