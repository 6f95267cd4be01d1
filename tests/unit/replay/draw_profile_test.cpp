// The Draw groove metric (replay/draw_profile.h): the base surfaces it recognises, exact
// heights read as no error, an off-profile point read as its offset, the icosphere's flat
// faces not counted, and Draw strokes the engine makes on a plane and a sphere that follow
// the profile their falloff predicts.

#include "replay/draw_profile.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "engine/mesh/primitives.h"
#include "engine/ops/sculpt.h"
#include "engine/sculptor.h"
#include "support/sculpt_support.h"

namespace sculpt::replay {
namespace {

using engine::TriMesh;
using engine::Vec3;

std::vector<engine::FaceHandle> all_faces(const TriMesh& m) {
  std::vector<engine::FaceHandle> faces;
  for (const auto f : m.faces()) faces.push_back(f);
  return faces;
}

TEST(DrawProfile, RecognisesPlanesAndSpheresOnly) {
  const auto plane = detect_profile_base(engine::make_plane(8, 8, 2.0f, 2.0f));
  ASSERT_TRUE(plane);
  EXPECT_EQ(plane->kind, ProfileBase::Kind::kPlane);
  EXPECT_FLOAT_EQ(plane->normal[2], 1.0f);  // the faces face +z

  const auto sphere = detect_profile_base(engine::make_icosphere(2, 0.5f, Vec3(1, 2, 3)));
  ASSERT_TRUE(sphere);
  EXPECT_EQ(sphere->kind, ProfileBase::Kind::kSphere);
  EXPECT_NEAR(sphere->radius, 0.5f, 1e-5f);
  EXPECT_NEAR((sphere->point - Vec3(1, 2, 3)).norm(), 0.0f, 1e-5f);

  EXPECT_FALSE(detect_profile_base(engine::make_cube()));
  EXPECT_FALSE(detect_profile_base(engine::make_torus(16, 8, 1.0f, 0.35f)));
}

TEST(DrawProfile, ExactHeightsHaveNoErrorAndAnOffPointShowsItsOffset) {
  TriMesh m = engine::make_plane(64, 64, 2.0f, 2.0f);
  const ProfileBase base = *detect_profile_base(m);
  const TriMesh unsculpted = m;
  // two overlapping dabs, the second reaching the points the first raised
  const std::vector<DrawDab> dabs = {{Vec3(0.0f, 0.0f, 0.0f), 0.3f, 0.02f},
                                     {Vec3(0.1f, 0.0f, 0.0f), 0.3f, 0.02f}};
  double peak = 0.0;
  for (const auto v : m.vertices()) {
    Vec3 p = m.point(v);
    float h = 0.0f;
    for (const DrawDab& d : dabs)
      h += d.height * engine::brush_falloff((p + Vec3(0, 0, h) - d.center).norm() / d.radius);
    m.set_point(v, p + Vec3(0, 0, h));
    peak = std::max(peak, static_cast<double>(h));
  }
  const ProfileError exact = measure_draw_profile(unsculpted, base, m, all_faces(m), dabs);
  EXPECT_EQ(exact.vertices, m.n_vertices());
  EXPECT_GT(peak, 0.03);  // both dabs reach the middle
  EXPECT_NEAR(exact.peak_height, peak, 1e-6);
  EXPECT_LT(exact.max_error, 1e-6);

  // one point 0.005 under the groove
  engine::VertexHandle low;
  for (const auto v : m.vertices())
    if ((m.point(v) - Vec3(0.0f, 0.0f, m.point(v)[2])).norm() < 1e-6f) low = v;
  ASSERT_TRUE(low.is_valid());
  m.set_point(low, m.point(low) - Vec3(0.0f, 0.0f, 0.005f));
  const ProfileError off = measure_draw_profile(unsculpted, base, m, all_faces(m), dabs);
  EXPECT_NEAR(off.max_error, 0.005, 1e-5);
  EXPECT_NEAR(off.rms_error, 0.005 / std::sqrt(static_cast<double>(m.n_vertices())), 1e-6);
}

TEST(DrawProfile, TheIcosphereFlatFacesAreNotAnError) {
  // points on the base's flat faces, no dab: heights between the flat face and the sphere
  TriMesh coarse = engine::make_icosphere(1);
  const ProfileBase base = *detect_profile_base(coarse);
  TriMesh on_faces = coarse;
  std::vector<engine::FaceHandle> faces = all_faces(on_faces);
  for (const auto f : faces) {
    const engine::FacePoints p = engine::face_points(on_faces, f);
    on_faces.split(f, (p.p[0] + p.p[1] + p.p[2]) / 3.0f);
  }
  const ProfileError e = measure_draw_profile(coarse, base, on_faces, all_faces(on_faces), {});
  EXPECT_LT(e.max_error, 1e-5);
  // a point moved inside its flat face is off the surface by as much
  const engine::VertexHandle inner(static_cast<int>(coarse.n_vertices()));
  const double depth = 0.1 * static_cast<double>(on_faces.point(inner).norm());
  on_faces.set_point(inner, on_faces.point(inner) * 0.9f);
  EXPECT_NEAR(measure_draw_profile(coarse, base, on_faces, all_faces(on_faces), {}).max_error,
              depth, 1e-5);
}

// A Draw stroke through the engine: straight on the plane or along the sphere's great circle,
// dabs a tenth of the radius apart; returns its groove's error
ProfileError engine_groove(bool sphere, float radius, float detail, float strength) {
  TriMesh base_mesh = sphere ? engine::make_icosphere(4) : engine::make_plane(32, 32, 2.0f, 2.0f);
  const TriMesh unsculpted = base_mesh;
  const ProfileBase base = *detect_profile_base(base_mesh);
  engine::Sculptor s{engine::AdaptiveMesh(std::move(base_mesh))};
  engine::BrushSettings brush = test::standard_brush();
  brush.radius_world = radius;
  brush.detail_size = detail;
  brush.strength = strength;
  EXPECT_TRUE(s.begin_stroke(brush).is_ok());
  std::vector<DrawDab> dabs;
  const int n = 40;
  for (int i = 0; i < n; ++i) {
    const float t = (static_cast<float>(i) - 0.5f * (n - 1)) * 0.1f * radius;
    const Vec3 p = sphere ? Vec3(std::sin(t), 0.0f, std::cos(t)) : Vec3(t, 0.0f, 0.0f);
    const Vec3 normal = sphere ? p : Vec3(0, 0, 1);
    engine::DabResult r;
    EXPECT_TRUE(s.dab(test::point_dab(p, normal), &r).is_ok());
    for (const engine::BrushSphere& b : r.spheres)
      dabs.push_back({b.center, b.radius_world, engine::kDrawDepth * radius * strength});
  }
  EXPECT_TRUE(s.end_stroke().is_ok());
  const TriMesh& m = s.mesh().mesh();
  std::vector<engine::FaceHandle> faces;
  for (const auto f : m.faces())
    if (!m.status(f).deleted()) faces.push_back(f);
  return measure_draw_profile(unsculpted, base, m, faces, dabs);
}

TEST(DrawProfile, EngineGroovesFollowTheProfileTheirFalloffPredicts) {
  struct Case {
    bool sphere;
    float radius, detail, strength;
  };
  for (const Case c : {Case{false, 0.1f, 0.01f, 0.5f}, Case{false, 0.2f, 0.01f, 1.0f},
                       Case{true, 0.1f, 0.01f, 0.5f}, Case{true, 0.1f, 0.005f, 1.0f}}) {
    const ProfileError e = engine_groove(c.sphere, c.radius, c.detail, c.strength);
    SCOPED_TRACE(::testing::Message() << (c.sphere ? "sphere" : "plane") << " r " << c.radius
                                      << " detail " << c.detail << " strength " << c.strength);
    ASSERT_GT(e.peak_height, 0.0);
    // a crumpled or held-back groove is off by a good part of its height
    EXPECT_LT(e.rms_error, 0.03 * e.peak_height);
    EXPECT_LT(e.max_error, 0.12 * e.peak_height);
  }
}

}  // namespace
}  // namespace sculpt::replay
