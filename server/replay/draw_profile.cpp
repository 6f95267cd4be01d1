#include "replay/draw_profile.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "engine/mesh/adaptive_mesh.h"
#include "engine/ops/sculpt.h"

namespace sculpt::replay {

std::optional<ProfileBase> detect_profile_base(const engine::TriMesh& base) {
  if (base.n_vertices() < 4 || base.n_faces() == 0) return std::nullopt;
  engine::Vec3 lo(base.point(*base.vertices_begin())), hi = lo;
  double sum[3] = {0.0, 0.0, 0.0};
  for (const auto v : base.vertices()) {
    const engine::Vec3& p = base.point(v);
    lo.minimize(p);
    hi.maximize(p);
    for (int k = 0; k < 3; ++k) sum[k] += p[k];
  }
  const float tolerance = 1e-5f * (hi - lo).norm();
  const double n = static_cast<double>(base.n_vertices());
  const engine::Vec3 centroid(static_cast<float>(sum[0] / n), static_cast<float>(sum[1] / n),
                              static_cast<float>(sum[2] / n));

  // a plane: one axis without extent (the primitives' planes are axis-aligned)
  for (int axis = 0; axis < 3; ++axis) {
    if (hi[axis] - lo[axis] > tolerance) continue;
    ProfileBase b;
    b.kind = ProfileBase::Kind::kPlane;
    b.point = centroid;
    b.normal = engine::Vec3(0.0f);
    b.normal[axis] = 1.0f;
    // the side the faces face is "up"
    const auto f = *base.faces_begin();
    const auto fv = base.cfv_begin(f);
    const engine::Vec3 a = base.point(*fv), c1 = base.point(*std::next(fv)),
                       c2 = base.point(*std::next(fv, 2));
    if (OpenMesh::dot(OpenMesh::cross(c1 - a, c2 - a), b.normal) < 0.0f) b.normal = -b.normal;
    return b;
  }
  float r_min = std::numeric_limits<float>::max(), r_max = 0.0f;
  for (const auto v : base.vertices()) {
    const float r = (base.point(v) - centroid).norm();
    r_min = std::min(r_min, r);
    r_max = std::max(r_max, r);
  }
  if (r_max - r_min > tolerance || r_min <= tolerance) return std::nullopt;
  // the vertices of a cube lie on a sphere too: a sphere's faces face away from its centre
  const float kFacing = std::cos(20.0f * 3.14159265f / 180.0f);
  for (const auto f : base.faces()) {
    const engine::FacePoints p = engine::face_points(base, f);
    const engine::Vec3 normal = OpenMesh::cross(p.p[1] - p.p[0], p.p[2] - p.p[0]);
    const engine::Vec3 out = (p.p[0] + p.p[1] + p.p[2]) / 3.0f - centroid;
    if (OpenMesh::dot(normal, out) < kFacing * normal.norm() * out.norm()) return std::nullopt;
  }
  ProfileBase b;
  b.kind = ProfileBase::Kind::kSphere;
  b.point = centroid;
  b.radius = 0.5f * (r_min + r_max);
  return b;
}

ProfileError measure_draw_profile(const engine::TriMesh& base, const ProfileBase& surface,
                                  const engine::TriMesh& result,
                                  const std::vector<engine::FaceHandle>& faces,
                                  const std::vector<DrawDab>& dabs) {
  const bool sphere = surface.kind == ProfileBase::Kind::kSphere;
  const auto foot = [&](const engine::Vec3& p) {
    if (!sphere) return p - surface.normal * OpenMesh::dot(p - surface.point, surface.normal);
    const engine::Vec3 d = p - surface.point;
    const float len = d.norm();
    return len > 0.0f ? surface.point + d * (surface.radius / len) : p;
  };

  // the unsculpted flat faces, read along the radius (only a sphere has them off its surface)
  std::optional<engine::AdaptiveMesh> flat;
  if (sphere) flat.emplace(engine::TriMesh(base));

  ProfileError e;
  double squares = 0.0;
  std::vector<bool> seen(result.n_vertices(), false);
  for (const engine::FaceHandle f : faces) {
    for (const auto v : result.fv_range(f)) {
      const auto i = static_cast<std::size_t>(v.idx());
      if (seen[i]) continue;
      seen[i] = true;
      const engine::Vec3 p = result.point(v);
      const engine::Vec3 at = foot(p);
      // each dab in order, at the distance from its centre to where the point has risen so
      // far (a dab placed on the unsculpted surface reaches a raised point less)
      const engine::Vec3 up = sphere ? (at - surface.point) / surface.radius : surface.normal;
      double predicted = 0.0;
      for (std::size_t k = 0; k < dabs.size(); ++k) {
        const engine::Vec3 risen = at + up * static_cast<float>(predicted);
        const float d = (risen - dabs[k].center).norm();
        if (d < dabs[k].radius)
          predicted += static_cast<double>(dabs[k].height) *
                       static_cast<double>(engine::brush_falloff(d / dabs[k].radius));
      }
      double height, low_offset = 0.0;  // exact heights: [predicted + low_offset, predicted]
      if (!sphere) {
        height = static_cast<double>(OpenMesh::dot(p - surface.point, surface.normal));
      } else {
        const engine::Vec3 out = p - surface.point;
        const float len = out.norm();
        height = static_cast<double>(len - surface.radius);
        if (len > 0.0f) {
          const engine::Vec3 dir = out / len;
          const auto hit = flat->pick(surface.point + dir * (3.0f * surface.radius), -dir);
          if (hit)
            low_offset = std::min(
                0.0, static_cast<double>((hit->point - surface.point).norm() - surface.radius));
        }
      }
      const double error = std::max({0.0, predicted + low_offset - height, height - predicted});
      ++e.vertices;
      e.peak_height = std::max(e.peak_height, std::abs(predicted));
      e.max_error = std::max(e.max_error, error);
      squares += error * error;
    }
  }
  if (e.vertices) e.rms_error = std::sqrt(squares / static_cast<double>(e.vertices));
  return e;
}

}  // namespace sculpt::replay
