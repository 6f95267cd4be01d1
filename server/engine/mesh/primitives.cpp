#include "engine/mesh/primitives.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <vector>

namespace sculpt::engine {
namespace {

using Triangle = std::array<std::uint32_t, 3>;
using DVec = std::array<double, 3>;

// Builds an OpenMesh mesh from index arrays in one pass: reserve, then vertices in order,
// then faces in order, so handles equal array indices.
TriMesh build_mesh(const std::vector<Vec3>& points, const std::vector<Triangle>& triangles) {
  TriMesh mesh;
  // note: E = V + F - chi; chi <= 2 for every shape here, so V + F is a safe upper bound
  mesh.reserve(points.size(), points.size() + triangles.size(), triangles.size());
  // note: OpenMesh leaves new normals uninitialized (VectorT's default constructor);
  // zero them so the arrays are fully defined and deterministic
  for (const Vec3& p : points) mesh.set_normal(mesh.add_vertex(p), Vec3(0.0f));
  for (const Triangle& t : triangles) {
    [[maybe_unused]] const FaceHandle f =
        mesh.add_face(VertexHandle(static_cast<int>(t[0])), VertexHandle(static_cast<int>(t[1])),
                      VertexHandle(static_cast<int>(t[2])));
    assert(f.is_valid() && "primitive triangle rejected by OpenMesh (non-manifold)");
  }
  return mesh;
}

DVec normalized(const DVec& v) {
  const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  return {v[0] / n, v[1] / n, v[2] / n};
}

// Edge -> midpoint vertex index, open addressing over a power-of-two table. Replaces an
// unordered_map: one level-8 pass inserts 1.3M edges.
class MidpointTable {
 public:
  explicit MidpointTable(std::size_t n_edges) {
    std::size_t capacity = 16;
    shift_ = 60;
    while (capacity < 2 * n_edges) {
      capacity *= 2;
      --shift_;
    }
    keys_.assign(capacity, kEmpty);
    values_.resize(capacity);
    mask_ = capacity - 1;
  }

  // Index of the midpoint of edge (a, b); creates it (projected onto the unit sphere) on
  // first sight. The edge is undirected.
  std::uint32_t midpoint(std::uint32_t a, std::uint32_t b, std::vector<DVec>& unit_points) {
    const std::uint64_t key = (std::uint64_t{std::min(a, b)} << 32) | std::max(a, b);
    // fibonacci hashing: the top bits of key * 2^64 / phi
    std::size_t slot = static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> shift_);
    while (keys_[slot] != kEmpty) {
      if (keys_[slot] == key) return values_[slot];
      slot = (slot + 1) & mask_;
    }
    const DVec& pa = unit_points[a];
    const DVec& pb = unit_points[b];
    const auto index = static_cast<std::uint32_t>(unit_points.size());
    unit_points.push_back(normalized({pa[0] + pb[0], pa[1] + pb[1], pa[2] + pb[2]}));
    keys_[slot] = key;
    values_[slot] = index;
    return index;
  }

 private:
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint32_t> values_;
  std::size_t mask_ = 0;
  int shift_ = 60;
};

}  // namespace

TriMesh make_icosphere(int subdivisions, float radius, Vec3 center) {
  subdivisions = std::clamp(subdivisions, 0, kMaxIcosphereSubdivisions);

  // the icosahedron: 12 vertices on the three golden rectangles, 20 faces CCW from outside
  const double t = std::numbers::phi;
  std::vector<DVec> unit_points = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                   {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                   {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  for (DVec& p : unit_points) p = normalized(p);
  std::vector<Triangle> triangles = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                     {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                     {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                     {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};

  // split every face 1:4; a midpoint is created once per edge, by the first face that sees it
  std::vector<Triangle> next;
  for (int level = 0; level < subdivisions; ++level) {
    const std::size_t n_edges = triangles.size() * 3 / 2;
    MidpointTable table(n_edges);
    unit_points.reserve(unit_points.size() + n_edges);
    next.clear();
    next.reserve(triangles.size() * 4);
    for (const Triangle& f : triangles) {
      const std::uint32_t ab = table.midpoint(f[0], f[1], unit_points);
      const std::uint32_t bc = table.midpoint(f[1], f[2], unit_points);
      const std::uint32_t ca = table.midpoint(f[2], f[0], unit_points);
      next.push_back({f[0], ab, ca});
      next.push_back({f[1], bc, ab});
      next.push_back({f[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    triangles.swap(next);
  }

  // scale and translate in double, round once to float
  std::vector<Vec3> points;
  points.reserve(unit_points.size());
  for (const DVec& u : unit_points) {
    points.emplace_back(static_cast<float>(center[0] + double{radius} * u[0]),
                        static_cast<float>(center[1] + double{radius} * u[1]),
                        static_cast<float>(center[2] + double{radius} * u[2]));
  }
  return build_mesh(points, triangles);
}

TriMesh make_cube(float half_size, Vec3 center) {
  // vertex i has x = bit 0, y = bit 1, z = bit 2 (0 -> -half_size, 1 -> +half_size)
  std::vector<Vec3> points;
  points.reserve(8);
  for (int i = 0; i < 8; ++i) {
    points.push_back(center + Vec3((i & 1) ? half_size : -half_size,
                                   (i & 2) ? half_size : -half_size,
                                   (i & 4) ? half_size : -half_size));
  }
  // one quad per side, CCW seen from outside: -x, +x, -y, +y, -z, +z
  const std::array<std::array<std::uint32_t, 4>, 6> quads = {
      {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}}};
  std::vector<Triangle> triangles;
  triangles.reserve(12);
  for (const auto& q : quads) {
    triangles.push_back({q[0], q[1], q[2]});
    triangles.push_back({q[0], q[2], q[3]});
  }
  return build_mesh(points, triangles);
}

TriMesh make_plane(int cells_x, int cells_y, float size_x, float size_y) {
  cells_x = std::max(cells_x, 1);
  cells_y = std::max(cells_y, 1);
  const auto nx = static_cast<std::uint32_t>(cells_x) + 1;
  const auto ny = static_cast<std::uint32_t>(cells_y) + 1;

  // row-major grid of vertices, x fastest
  std::vector<Vec3> points;
  points.reserve(std::size_t{nx} * ny);
  for (std::uint32_t j = 0; j < ny; ++j) {
    const double y = (double(j) / cells_y - 0.5) * size_y;
    for (std::uint32_t i = 0; i < nx; ++i) {
      const double x = (double(i) / cells_x - 0.5) * size_x;
      points.emplace_back(static_cast<float>(x), static_cast<float>(y), 0.0f);
    }
  }
  // two triangles per cell, CCW seen from +z
  std::vector<Triangle> triangles;
  triangles.reserve(2 * std::size_t(cells_x) * std::size_t(cells_y));
  for (std::uint32_t j = 0; j + 1 < ny; ++j) {
    for (std::uint32_t i = 0; i + 1 < nx; ++i) {
      const std::uint32_t a = j * nx + i, b = a + 1, c = a + nx + 1, d = a + nx;
      triangles.push_back({a, b, c});
      triangles.push_back({a, c, d});
    }
  }
  return build_mesh(points, triangles);
}

TriMesh make_torus(int major_segments, int minor_segments, float major_radius, float minor_radius) {
  const auto n_major = static_cast<std::uint32_t>(std::max(major_segments, 3));
  const auto n_minor = static_cast<std::uint32_t>(std::max(minor_segments, 3));

  // vertex (i, j): angle u = 2 pi i / n_major around z, v = 2 pi j / n_minor around the tube
  std::vector<Vec3> points;
  points.reserve(std::size_t{n_major} * n_minor);
  for (std::uint32_t i = 0; i < n_major; ++i) {
    const double u = 2.0 * std::numbers::pi * i / n_major;
    for (std::uint32_t j = 0; j < n_minor; ++j) {
      const double v = 2.0 * std::numbers::pi * j / n_minor;
      const double ring = double{major_radius} + double{minor_radius} * std::cos(v);
      points.emplace_back(static_cast<float>(ring * std::cos(u)),
                          static_cast<float>(ring * std::sin(u)),
                          static_cast<float>(double{minor_radius} * std::sin(v)));
    }
  }
  // note: (du, dv) is a right-handed frame with the outward tube normal, so the quad
  // (i, j) -> (i+1, j) -> (i+1, j+1) -> (i, j+1) is CCW seen from outside
  auto index = [&](std::uint32_t i, std::uint32_t j) {
    return (i % n_major) * n_minor + (j % n_minor);
  };
  std::vector<Triangle> triangles;
  triangles.reserve(2 * std::size_t{n_major} * n_minor);
  for (std::uint32_t i = 0; i < n_major; ++i) {
    for (std::uint32_t j = 0; j < n_minor; ++j) {
      const std::uint32_t a = index(i, j), b = index(i + 1, j), c = index(i + 1, j + 1),
                          d = index(i, j + 1);
      triangles.push_back({a, b, c});
      triangles.push_back({a, c, d});
    }
  }
  return build_mesh(points, triangles);
}

}  // namespace sculpt::engine
