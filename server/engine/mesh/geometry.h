#pragma once
// Small geometric kernels shared by the operators: triangle measures, the paper's split
// criterion, triangle/sphere and ray/triangle tests. All inline, no allocation.

#include <algorithm>
#include <cmath>

#include "engine/mesh/trimesh.h"

namespace sculpt::engine {

inline constexpr float kSqrt3 = 1.7320508075688772f;

// Incircle radius of an equilateral triangle of edge `edge_length`: the paper's split
// threshold for a detail size given as a target edge length (d / (2 sqrt 3)).
inline float incircle_threshold(float edge_length) { return edge_length / (2.0f * kSqrt3); }

// Two faces whose unit normals have a dot below this (they bend more than 45 degrees across
// their edge) meet at a crease: a hard edge of the shape that refinement and relaxation keep
// where it is (a cube's edges; a smooth surface at the detail size bends far less).
inline constexpr float kCreaseCosine = 0.70710678f;  // cos(45 degrees): an icosahedron bends 41.8

// Twice the area of triangle (a, b, c) as a vector: |n| = 2 * area, direction = normal.
inline Vec3 area_vector(const Vec3& a, const Vec3& b, const Vec3& c) {
  return OpenMesh::cross(b - a, c - a);
}

// Incircle radius r = 2A / P (paper section 3.1, figure 12). Zero for degenerate triangles.
inline float incircle_radius(const Vec3& a, const Vec3& b, const Vec3& c) {
  const float perimeter = (b - a).norm() + (c - b).norm() + (a - c).norm();
  if (perimeter <= 0.0f) return 0.0f;
  return area_vector(a, b, c).norm() / perimeter;
}

// Smallest interior angle of triangle (a, b, c) in radians.
inline float min_angle(const Vec3& a, const Vec3& b, const Vec3& c) {
  auto angle = [](const Vec3& p, const Vec3& q, const Vec3& r) {
    const Vec3 u = q - p, v = r - p;
    const float nu = u.norm(), nv = v.norm();
    if (nu <= 0.0f || nv <= 0.0f) return 0.0f;
    return std::acos(std::clamp(OpenMesh::dot(u, v) / (nu * nv), -1.0f, 1.0f));
  };
  return std::min({angle(a, b, c), angle(b, c, a), angle(c, a, b)});
}

// Cosine of the smallest interior angle of triangle (a, b, c) (the largest of the three
// cosines): compares shapes without acos. 1 for a degenerate triangle.
inline float min_angle_cosine(const Vec3& a, const Vec3& b, const Vec3& c) {
  auto cosine = [](const Vec3& p, const Vec3& q, const Vec3& r) {
    const Vec3 u = q - p, v = r - p;
    const float n2 = u.sqrnorm() * v.sqrnorm();
    return n2 > 0.0f ? OpenMesh::dot(u, v) / std::sqrt(n2) : 1.0f;
  };
  return std::max({cosine(a, b, c), cosine(b, c, a), cosine(c, a, b)});
}

// Closest point on triangle (a, b, c) to p (Ericson, Real-Time Collision Detection 5.1.5).
inline Vec3 closest_point_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const float d1 = OpenMesh::dot(ab, ap), d2 = OpenMesh::dot(ac, ap);
  if (d1 <= 0.0f && d2 <= 0.0f) return a;
  const Vec3 bp = p - b;
  const float d3 = OpenMesh::dot(ab, bp), d4 = OpenMesh::dot(ac, bp);
  if (d3 >= 0.0f && d4 <= d3) return b;
  const float vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0f && d1 >= 0.0f && d3 <= 0.0f) return a + ab * (d1 / (d1 - d3));
  const Vec3 cp = p - c;
  const float d5 = OpenMesh::dot(ab, cp), d6 = OpenMesh::dot(ac, cp);
  if (d6 >= 0.0f && d5 <= d6) return c;
  const float vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0f && d2 >= 0.0f && d6 <= 0.0f) return a + ac * (d2 / (d2 - d6));
  const float va = d3 * d6 - d5 * d4;
  if (va <= 0.0f && (d4 - d3) >= 0.0f && (d5 - d6) >= 0.0f)
    return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  const float denom = 1.0f / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

// True when any part of triangle (a, b, c) lies inside the closed ball (center, radius):
// a face much larger than the brush, with all its vertices outside, is still found.
inline bool triangle_intersects_sphere(const Vec3& a, const Vec3& b, const Vec3& c,
                                       const Vec3& center, float radius) {
  return (closest_point_on_triangle(center, a, b, c) - center).sqrnorm() <= radius * radius;
}

// Ray/triangle intersection (Moller-Trumbore, two-sided). Returns the ray parameter t >= 0
// of the hit, or a negative value on a miss.
inline float ray_triangle(const Vec3& origin, const Vec3& dir, const Vec3& a, const Vec3& b,
                          const Vec3& c) {
  const Vec3 e1 = b - a, e2 = c - a;
  const Vec3 p = OpenMesh::cross(dir, e2);
  const float det = OpenMesh::dot(e1, p);
  if (std::fabs(det) < 1e-20f) return -1.0f;
  const float inv = 1.0f / det;
  const Vec3 s = origin - a;
  const float u = OpenMesh::dot(s, p) * inv;
  if (u < 0.0f || u > 1.0f) return -1.0f;
  const Vec3 q = OpenMesh::cross(s, e1);
  const float v = OpenMesh::dot(dir, q) * inv;
  if (v < 0.0f || u + v > 1.0f) return -1.0f;
  const float t = OpenMesh::dot(e2, q) * inv;
  return t >= 0.0f ? t : -1.0f;
}

// Axis-aligned box; empty when min > max.
struct Aabb {
  Vec3 min{std::numeric_limits<float>::max()};
  Vec3 max{std::numeric_limits<float>::lowest()};

  bool empty() const { return min[0] > max[0]; }
  void expand(const Vec3& p) {
    min.minimize(p);
    max.maximize(p);
  }
  void expand(const Aabb& b) {
    if (b.empty()) return;
    min.minimize(b.min);
    max.maximize(b.max);
  }
  Vec3 center() const { return (min + max) * 0.5f; }
  Vec3 extent() const { return max - min; }
  float surface_area() const {
    if (empty()) return 0.0f;
    const Vec3 e = extent();
    return 2.0f * (e[0] * e[1] + e[1] * e[2] + e[2] * e[0]);
  }
  bool contains(const Aabb& b) const {
    return b.empty() ||
           (!empty() && min[0] <= b.min[0] && min[1] <= b.min[1] && min[2] <= b.min[2] &&
            max[0] >= b.max[0] && max[1] >= b.max[1] && max[2] >= b.max[2]);
  }
  bool intersects_sphere(const Vec3& c, float r) const {
    if (empty()) return false;
    float d2 = 0.0f;
    for (int i = 0; i < 3; ++i) {
      const float v = std::clamp(c[i], min[i], max[i]) - c[i];
      d2 += v * v;
    }
    return d2 <= r * r;
  }
  // Slab test; returns the entry parameter (>= 0) or a negative value on a miss.
  float ray_entry(const Vec3& origin, const Vec3& inv_dir, float t_max) const {
    if (empty()) return -1.0f;
    float t0 = 0.0f, t1 = t_max;
    for (int i = 0; i < 3; ++i) {
      float ta = (min[i] - origin[i]) * inv_dir[i];
      float tb = (max[i] - origin[i]) * inv_dir[i];
      if (ta > tb) std::swap(ta, tb);
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
      if (t0 > t1) return -1.0f;
    }
    return t0;
  }
};

}  // namespace sculpt::engine
