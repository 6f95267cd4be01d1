#include "support/sculpt_support.h"

#include <cmath>

#include "engine/mesh/geometry.h"

namespace sculpt::test {

using engine::Vec3;

engine::BrushSettings standard_brush() {
  engine::BrushSettings b;
  b.tool = engine::BrushTool::kDraw;
  b.radius_world = 0.1f;
  b.strength = 0.5f;
  b.detail_mode = engine::DetailMode::kConstant;
  b.detail_size = 0.01f;
  return b;
}

engine::Dab point_dab(const Vec3& p, const Vec3& n, float pressure) {
  engine::Dab d;
  d.kind = engine::Dab::Kind::kSurfacePoint;
  d.position = p;
  d.direction = n;
  d.pressure = pressure;
  return d;
}

engine::Dab standard_dab(int i) {
  const double a = (i - 63.5) * 0.02;
  const Vec3 p(static_cast<float>(std::sin(a)), 0.0f, static_cast<float>(std::cos(a)));
  return point_dab(p, p);
}

void run_standard_stroke(engine::Sculptor& s, const engine::BrushSettings& brush) {
  ASSERT_TRUE(s.begin_stroke(brush).is_ok());
  for (int i = 0; i < 128; ++i) ASSERT_TRUE(s.dab(standard_dab(i)).is_ok());
  ASSERT_TRUE(s.end_stroke().is_ok());
}

::testing::AssertionResult mesh_is_valid(const engine::AdaptiveMesh& mesh, long euler,
                                         bool expect_closed) {
  engine::InvariantOptions opts;
  opts.expected_euler = euler;
  opts.expect_closed = expect_closed;
  const engine::InvariantReport r = engine::check_invariants(mesh.mesh(), opts);
  if (r.ok) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << r.summary();
}

float max_incircle_ratio(const engine::AdaptiveMesh& mesh,
                         const std::vector<engine::BrushSphere>& spheres, float detail) {
  std::vector<engine::FaceHandle> faces;
  for (const auto& s : spheres) mesh.faces_in_sphere(s.center, s.radius_world, faces);
  const float t = engine::incircle_threshold(detail);
  float worst = 0.0f;
  const auto& m = mesh.mesh();
  for (auto f : faces) {
    Vec3 p[3];
    int i = 0;
    for (auto v : m.fv_range(f)) p[i++] = m.point(v);
    worst = std::max(worst, engine::incircle_radius(p[0], p[1], p[2]) / t);
  }
  return worst;
}

SurfaceSample random_surface_point(const engine::AdaptiveMesh& mesh, std::mt19937& rng) {
  const auto& m = mesh.mesh();
  std::uniform_int_distribution<int> pick(0, static_cast<int>(m.n_faces()) - 1);
  engine::FaceHandle f;
  do {
    f = engine::FaceHandle(pick(rng));
  } while (m.status(f).deleted());
  Vec3 p[3];
  int i = 0;
  for (auto v : m.fv_range(f)) p[i++] = m.point(v);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  float a = u(rng), b = u(rng);
  if (a + b > 1.0f) {
    a = 1.0f - a;
    b = 1.0f - b;
  }
  Vec3 n = engine::area_vector(p[0], p[1], p[2]);
  n.normalize();
  return {p[0] + (p[1] - p[0]) * a + (p[2] - p[0]) * b, n};
}

}  // namespace sculpt::test
