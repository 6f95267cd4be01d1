// Domain selection: big faces found, poles within two rings outside the sculpt domain
// added to the subdivision domain, farther ones not.

#include "engine/ops/domain.h"

#include <gtest/gtest.h>

#include <cmath>

#include "engine/mesh/primitives.h"

namespace sculpt::engine {
namespace {

// A flat disc: a centre vertex of valence `spokes` (a pole) with rings of vertices around
// it, triangulated as a fan then as strips.
TriMesh make_pole_disc(int spokes, int rings, float ring_width) {
  TriMesh m;
  std::vector<std::vector<VertexHandle>> ring(static_cast<std::size_t>(rings) + 1);
  ring[0].push_back(m.add_vertex(Vec3(0, 0, 0)));
  for (int r = 1; r <= rings; ++r)
    for (int i = 0; i < spokes; ++i) {
      const float a =
          2.0f * static_cast<float>(M_PI) * static_cast<float>(i) / static_cast<float>(spokes);
      const float rad = ring_width * static_cast<float>(r);
      ring[static_cast<std::size_t>(r)].push_back(
          m.add_vertex(Vec3(rad * std::cos(a), rad * std::sin(a), 0)));
    }
  for (int i = 0; i < spokes; ++i)
    m.add_face(ring[0][0], ring[1][static_cast<std::size_t>(i)],
               ring[1][static_cast<std::size_t>((i + 1) % spokes)]);
  for (int r = 1; r < rings; ++r)
    for (int i = 0; i < spokes; ++i) {
      const auto j = static_cast<std::size_t>(i), k = static_cast<std::size_t>((i + 1) % spokes);
      const auto& in = ring[static_cast<std::size_t>(r)];
      const auto& out = ring[static_cast<std::size_t>(r) + 1];
      m.add_face(in[j], out[j], out[k]);
      m.add_face(in[j], out[k], in[k]);
    }
  return m;
}

TEST(Domain, SculptDomainHoldsEveryFaceMeetingTheBall) {
  AdaptiveMesh am(make_cube(1.0f));
  FaceSet d;
  select_sculpt_domain(am, Vec3(0.5f, -0.1f, 1.05f), 0.1f, d);
  ASSERT_EQ(d.faces.size(), 1u);  // one big triangle, no vertex within 0.5 of the centre
  EXPECT_TRUE(d.contains(am, d.faces[0]));
}

TEST(Domain, PoleWithinTwoRingsJoinsTheSubdivisionDomain) {
  AdaptiveMesh am(make_pole_disc(14, 8, 0.1f));
  FaceSet sculpt, sub;
  // a ball on ring 3, away from the centre: the pole (ring 0) is within 2 rings of the rim
  select_sculpt_domain(am, Vec3(0.3f, 0.0f, 0.0f), 0.05f, sculpt);
  ASSERT_FALSE(sculpt.faces.empty());
  const int poles = select_subdivision_domain(am, sculpt, DomainOptions{}, sub);
  EXPECT_EQ(poles, 1);
  for (auto f : am.mesh().vf_range(VertexHandle(0))) EXPECT_TRUE(sub.contains(am, f));
  EXPECT_EQ(sub.faces.size(), sculpt.faces.size() + 14u - 0u) << "every fan face of the pole added";
}

TEST(Domain, PoleFartherAwayIsLeftAlone) {
  AdaptiveMesh am(make_pole_disc(14, 10, 0.1f));
  FaceSet sculpt, sub;
  select_sculpt_domain(am, Vec3(0.7f, 0.0f, 0.0f), 0.05f, sculpt);
  ASSERT_FALSE(sculpt.faces.empty());
  EXPECT_EQ(select_subdivision_domain(am, sculpt, DomainOptions{}, sub), 0);
  EXPECT_EQ(sub.faces.size(), sculpt.faces.size());
}

TEST(Domain, InteriorVerticesHaveAllFacesInTheDomain) {
  AdaptiveMesh am(make_icosphere(4));
  FaceSet d;
  select_sculpt_domain(am, Vec3(0, 0, 1), 0.3f, d);
  std::vector<VertexHandle> inner;
  interior_vertices(am, d, inner);
  ASSERT_FALSE(inner.empty());
  for (VertexHandle v : inner)
    for (auto f : am.mesh().vf_range(v)) ASSERT_TRUE(d.contains(am, f));
}

}  // namespace
}  // namespace sculpt::engine
