// The operators' scratch (ops/scratch.h): buffers carry nothing from one call to the next
// that a result depends on, so a scratch warmed on a larger mesh, reused call after call,
// gives the same mesh bit for bit as buffers fresh for every call.

#include "engine/ops/scratch.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "engine/mesh/adaptive_mesh.h"
#include "engine/mesh/primitives.h"
#include "engine/pipeline.h"

namespace sculpt::engine {
namespace {

TEST(PassStamps, ANewPassForgetsTheLastOne) {
  PassStamps s;
  s.begin_pass(4);
  EXPECT_FALSE(s.is_set(2));
  s.set(2);
  s.set(9);  // beyond the size given: grows
  EXPECT_TRUE(s.is_set(2));
  EXPECT_TRUE(s.is_set(9));
  EXPECT_FALSE(s.is_set(3));
  EXPECT_FALSE(s.is_set(1000));  // never sized: unset, not out of bounds
  s.unset(2);
  EXPECT_FALSE(s.is_set(2));
  s.begin_pass(4);
  EXPECT_FALSE(s.is_set(9));
}

// One dab's operator chain as the pipeline runs it, with `scratch` (null: the overloads
// that make buffers of their own for each call).
void dab(AdaptiveMesh& mesh, BrushTool tool, const Vec3& center, float radius, float detail,
         OperatorScratch* scratch) {
  FaceSet sculpt_domain, domain;
  std::vector<FaceHandle> changed;
  GrabRegion grab;
  SculptInput input;
  input.center = center;
  input.normal = center;
  input.radius_world = radius;
  input.strength = 1.0f;
  select_sculpt_domain(mesh, center, radius, sculpt_domain);
  if (scratch != nullptr)
    sculpt(mesh, sculpt_domain, tool, input, grab, scratch->sculpt);
  else
    sculpt(mesh, sculpt_domain, tool, input, grab);
  select_subdivision_domain(mesh, sculpt_domain, DomainOptions{}, domain);
  if (scratch != nullptr) {
    subdivide(mesh, domain, center, radius, detail, SubdivideOptions{}, scratch->subdivide,
              &changed);
    flip_edges(mesh, domain, detail, FlipOptions{}, scratch->flip);
    relax(mesh, domain, detail, RelaxOptions{}, scratch->relax);
  } else {
    subdivide(mesh, domain, center, radius, detail, SubdivideOptions{}, &changed);
    flip_edges(mesh, domain, detail, FlipOptions{});
    relax(mesh, domain, detail, RelaxOptions{});
  }
  mesh.refresh_normals();
}

// A stroke of `dabs` dabs along a circle of the unit sphere, cycling through tools that take
// every guard's path: dabs a hundredth of a radian apart at full strength pile the surface
// up, so Pinch and Crease pleat it (sculpt's crossing check finds crossing pairs and
// relaxation untangles), Draw and Inflate refine, Smooth moves the refined vertices back.
void stroke(AdaptiveMesh& mesh, int dabs, float detail, OperatorScratch* scratch) {
  const BrushTool tools[] = {BrushTool::kDraw, BrushTool::kPinch, BrushTool::kCrease,
                             BrushTool::kInflate, BrushTool::kSmooth};
  for (int i = 0; i < dabs; ++i) {
    const float a = 0.01f * static_cast<float>(i);
    dab(mesh, tools[i % 5], Vec3(std::cos(a), 0.3f, std::sin(a)).normalized(), 0.25f, detail,
        scratch);
  }
}

bool bit_identical(const TriMesh& a, const TriMesh& b) {
  if (a.n_vertices() != b.n_vertices() || a.n_faces() != b.n_faces()) return false;
  if (std::memcmp(a.points(), b.points(), a.n_vertices() * sizeof(Vec3)) != 0) return false;
  for (std::size_t i = 0; i < a.n_faces(); ++i) {
    const FaceHandle f(static_cast<int>(i));
    if (a.status(f).deleted() != b.status(f).deleted()) return false;
    if (a.status(f).deleted()) continue;
    auto va = a.cfv_begin(f), vb = b.cfv_begin(f);
    for (int k = 0; k < 3; ++k, ++va, ++vb)
      if (*va != *vb) return false;
  }
  return true;
}

TEST(OperatorScratch, AWarmScratchGivesTheSameMeshAsFreshBuffers) {
  // warm the scratch on a finer, larger mesh (its per-element arrays are longer and hold
  // the numbers of many passes), then with the same stroke on the same base (what its lists
  // hold names the very handles the next run meets)
  OperatorScratch scratch;
  AdaptiveMesh larger(make_icosphere(5)), same(make_icosphere(3));
  stroke(larger, 10, 0.02f, &scratch);
  stroke(same, 30, 0.03f, &scratch);

  AdaptiveMesh reused(make_icosphere(3)), fresh(make_icosphere(3));
  stroke(reused, 30, 0.03f, &scratch);
  stroke(fresh, 30, 0.03f, nullptr);
  ASSERT_GT(reused.mesh().n_faces(), 1280u);  // the stroke refined
  EXPECT_TRUE(bit_identical(reused.mesh(), fresh.mesh()));
  EXPECT_EQ(reused.fingerprint(), fresh.fingerprint());
}

}  // namespace
}  // namespace sculpt::engine
