#include "engine/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace sculpt::engine {
namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point& t) {
  const auto now = Clock::now();
  const double ms = std::chrono::duration<double, std::milli>(now - t).count();
  t = now;
  return ms;
}

// World detail size (target edge length) of a dab.
float resolve_detail(const BrushSettings& brush, const Dab& dab) {
  switch (brush.detail_mode) {
    case DetailMode::kConstant:
      return brush.detail_size;
    case DetailMode::kRelative:
      return brush.detail_size * dab.pixel_size_world;
    case DetailMode::kBrushRelative:
      return brush.detail_size * brush.radius_world;
  }
  return brush.detail_size;
}

Vec3 mirrored(const Vec3& p, int mask) {
  return Vec3((mask & 1) ? -p[0] : p[0], (mask & 2) ? -p[1] : p[1], (mask & 4) ? -p[2] : p[2]);
}

bool drags(BrushTool tool) { return tool == BrushTool::kGrab || tool == BrushTool::kSnakeHook; }

}  // namespace

OperatorTimes& OperatorTimes::operator+=(const OperatorTimes& o) {
  pick_ms += o.pick_ms;
  domain_ms += o.domain_ms;
  sculpt_ms += o.sculpt_ms;
  subdivide_ms += o.subdivide_ms;
  decimate_ms += o.decimate_ms;
  flip_ms += o.flip_ms;
  relax_ms += o.relax_ms;
  normals_ms += o.normals_ms;
  chunks_ms += o.chunks_ms;
  return *this;
}

void Pipeline::apply(AdaptiveMesh& mesh, const BrushSettings& brush, const Dab& dab,
                     StrokeState& stroke, DabResult& result) {
  result = DabResult{};
  const auto start = Clock::now();
  auto t = start;
  const bool has_previous = stroke.dabs > 0;

  // the dab's surface point: given, or picked against the mesh
  Vec3 center = dab.position, normal = dab.direction;
  if (dab.kind == Dab::Kind::kRay) {
    if (drags(brush.tool) && has_previous) {
      // dragging tools follow the ray in the plane through the previous centre that faces it
      const Vec3 d = dab.direction;
      const float tt = OpenMesh::dot(stroke.previous_center[0] - dab.position, d) / d.sqrnorm();
      center = dab.position + d * tt;
      normal = stroke.previous_normal[0];
    } else {
      const auto hit = mesh.pick(dab.position, dab.direction);
      result.times.pick_ms = ms_since(t);
      if (!hit) {
        result.total_ms = result.times.pick_ms;
        return;
      }
      center = hit->point;
      normal = hit->normal;
    }
  }
  const float n_len = normal.norm();
  normal = n_len > 0.0f ? normal / n_len : Vec3(0.0f, 0.0f, 1.0f);
  result.applied = true;
  result.detail_size_world = resolve_detail(brush, dab);

  const float radius = brush.radius_world;
  for (int mask = 0; mask < 8; ++mask) {
    if ((mask & 1 && !brush.mirror[0]) || (mask & 2 && !brush.mirror[1]) ||
        (mask & 4 && !brush.mirror[2]))
      continue;
    const int copy = mask;
    const Vec3 c = mirrored(center, mask), n = mirrored(normal, mask);
    SculptInput input;
    input.center = c;
    input.normal = n;
    input.has_previous = has_previous;
    input.previous_center = has_previous ? stroke.previous_center[copy] : c;
    input.radius_world = radius;
    input.strength = brush.strength * dab.pressure;
    input.invert = brush.invert;

    // 1 sculpt domain (Snake Hook drags what lies under the previous dab)
    t = Clock::now();
    const Vec3 select_at = brush.tool == BrushTool::kSnakeHook ? input.previous_center : c;
    select_sculpt_domain(mesh, select_at, radius, sculpt_domain_);
    result.sculpt_faces += sculpt_domain_.faces.size();
    result.times.domain_ms += ms_since(t);

    const bool grab = brush.tool == BrushTool::kGrab;
    if (brush.topology && !grab && brush.tool != BrushTool::kSnakeHook &&
        coarse_core(mesh, c, radius, result.detail_size_world)) {
      // refine before moving where the surface under the brush's core is far coarser than
      // the detail (a stroke's first dab on a coarse base): moved first, the few coarse
      // vertices would carry the dab and the points refinement adds would stay flat
      select_subdivision_domain(mesh, sculpt_domain_, options_.domain, domain_);
      result.domain_faces += domain_.faces.size();
      refine(mesh, domain_, BrushSphere{c, radius}, result.detail_size_world, result);
      mesh.refresh_normals();  // the sculpt step reads the new vertices' normals
      select_sculpt_domain(mesh, select_at, radius, sculpt_domain_);
    }

    // 4 sculpt
    const SculptStats s =
        grab ? drag_grab(mesh, input, brush.topology, result.detail_size_world, stroke.grab[copy],
                         result)
             : sculpt(mesh, sculpt_domain_, brush.tool, input, stroke.grab[copy], scratch_.sculpt);
    result.sculpt.vertices_moved += s.vertices_moved;
    result.times.sculpt_ms += ms_since(t);

    if (brush.topology && !grab) {
      // 2, 3 subdivision and relaxation domains
      if (brush.tool == BrushTool::kSnakeHook)
        select_sculpt_domain(mesh, c, radius, sculpt_domain_);
      select_subdivision_domain(mesh, sculpt_domain_, options_.domain, domain_);
      result.domain_faces += domain_.faces.size();
      result.times.domain_ms += ms_since(t);
      refine(mesh, domain_, BrushSphere{c, radius}, result.detail_size_world, result);
    }
    result.spheres.push_back(BrushSphere{c, radius});
    stroke.previous_center[copy] = c;
    stroke.previous_normal[copy] = n;
    // note: per copy, so a mirrored copy overlapping this one reads current normals
    t = Clock::now();
    mesh.refresh_normals();
    result.times.normals_ms += ms_since(t);
  }
  ++stroke.dabs;

  t = Clock::now();
  mesh.rebalance_chunks();
  result.times.chunks_ms += ms_since(t);
  result.total_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// Steps 5-6 and the extensions, over one domain.
namespace {

void add_stats(SubdivideStats& into, const SubdivideStats& s) {
  into.faces_split += s.faces_split;
  into.edges_split += s.edges_split;
  into.closure_faces += s.closure_faces;
  into.passes += s.passes;
  into.converged = into.converged && s.converged;
}

}  // namespace

// The relaxation domain also takes the ring the closure split (paper step 3 reuses the
// subdivision domain; its rim was changed too and is left with the worst shapes), and the
// corners the closure fanned into poles with all their faces, so flips can bring them back
// to a regular valence.
void Pipeline::absorb_closure(AdaptiveMesh& mesh, FaceSet& domain) {
  const TriMesh& m = mesh.mesh();
  for (FaceHandle f : changed_)
    if (!m.status(f).deleted()) domain.insert(mesh, f);
  for (FaceHandle f : changed_) {
    if (m.status(f).deleted()) continue;
    for (VertexHandle v : face_vertices(m, f)) {
      if (valence(m, v) <= options_.domain.pole_valence) continue;
      for (FaceHandle g : faces_around(m, v)) domain.insert(mesh, g);
    }
  }
  changed_.clear();
}

// Whether a face meeting the inner half of the ball has an incircle radius over
// kCoarseCore times the detail's threshold.
bool Pipeline::coarse_core(const AdaptiveMesh& mesh, const Vec3& center, float radius,
                           float detail) {
  constexpr float kCoarseCore = 2.0f;
  const float limit = kCoarseCore * incircle_threshold(detail);
  core_faces_.clear();
  mesh.faces_in_sphere(center, 0.5f * radius, core_faces_);
  for (const FaceHandle f : core_faces_) {
    const FacePoints p = face_points(mesh.mesh(), f);
    if (incircle_radius(p.p[0], p.p[1], p.p[2]) > limit) return true;
  }
  return false;
}

// Steps 5-6 and the extensions, over one domain.
void Pipeline::refine(AdaptiveMesh& mesh, FaceSet& domain, const BrushSphere& sphere, float detail,
                      DabResult& result) {
  auto t = Clock::now();
  changed_.clear();
  add_stats(result.subdivide, subdivide(mesh, domain, sphere.center, sphere.radius_world, detail,
                                        options_.subdivide, scratch_.subdivide, &changed_));
  result.times.subdivide_ms += ms_since(t);
  if (options_.decimate_enabled) {
    result.decimate.edges_collapsed +=
        decimate(mesh, domain, detail, options_.decimate).edges_collapsed;
    result.times.decimate_ms += ms_since(t);
  }
  absorb_closure(mesh, domain);
  if (options_.flip_enabled) {
    result.flip.edges_flipped +=
        flip_edges(mesh, domain, detail, options_.flip, scratch_.flip).edges_flipped;
    split_poles_in(mesh, domain, result);
    result.times.flip_ms += ms_since(t);
  }
  if (!options_.relax_enabled) return;
  // relax freely first (the detail guard would freeze faces near the threshold) ...
  constexpr float kNoDetailGuard = std::numeric_limits<float>::max();
  result.relax.vertices_moved +=
      relax(mesh, domain, kNoDetailGuard, options_.relax, scratch_.relax).vertices_moved;
  result.times.relax_ms += ms_since(t);

  // ... then split what relaxation stretched a hair past the threshold, so every face
  // under the stroke meets the detail size, and flip around that pass's changes with flips
  // that may not grow a face past it
  SubdivideOptions conform = options_.subdivide;
  conform.max_passes = 1;
  const SubdivideStats fix = subdivide(mesh, domain, sphere.center, sphere.radius_world, detail,
                                       conform, scratch_.subdivide, &changed_);
  add_stats(result.subdivide, fix);
  result.times.subdivide_ms += ms_since(t);
  if (fix.faces_split == 0 || !options_.flip_enabled) return;
  // note: a fresh set (the domain is not needed after this): only the changed faces
  domain.reset(mesh);
  for (FaceHandle f : changed_)
    if (!mesh.mesh().status(f).deleted()) domain.insert(mesh, f);
  changed_.clear();
  result.flip.edges_flipped +=
      flip_edges(mesh, domain, detail, options_.flip, scratch_.flip).edges_flipped;
  split_poles_in(mesh, domain, result);
  result.times.flip_ms += ms_since(t);
}

void Pipeline::split_poles_in(AdaptiveMesh& mesh, FaceSet& domain, DabResult& result) {
  const FlipStats poles = split_poles(mesh, domain, options_.domain.pole_valence, scratch_.flip);
  result.flip.edges_flipped += poles.edges_flipped;
  result.flip.poles_split += poles.poles_split;
}

// Grab's displacement is delta * w with fixed weights w <= 1 whose slope is at most 1.5 / r:
// one-to-one only while the drag is under r / 1.5, past that its leading side folds. So a
// drag is applied in steps of at most kGrabStep radii, and once the region has moved that
// far since it was captured it is captured again around the brush (which holds the region's
// core): every step is one-to-one, and so is their composition.
constexpr float kGrabStep = 0.5f;

SculptStats Pipeline::drag_grab(AdaptiveMesh& mesh, const SculptInput& input, bool topology,
                                float detail, GrabRegion& region, DabResult& result) {
  if (!input.has_previous || region.vertices.empty()) {
    // refine under the brush first, so the region grabbed holds the detail asked for (on a
    // coarse base the ball may hold a single vertex)
    select_sculpt_domain(mesh, input.center, input.radius_world, sculpt_domain_);
    if (topology) {
      select_subdivision_domain(mesh, sculpt_domain_, options_.domain, domain_);
      result.domain_faces += domain_.faces.size();
      refine(mesh, domain_, BrushSphere{input.center, input.radius_world}, detail, result);
      select_sculpt_domain(mesh, input.center, input.radius_world, sculpt_domain_);
    }
    region.anchor = input.center;
    return sculpt(mesh, sculpt_domain_, BrushTool::kGrab, input, region, scratch_.sculpt);
  }
  const Vec3 from = input.previous_center, drag = input.center - from;
  const float step = kGrabStep * input.radius_world;
  const int steps = std::max(1, static_cast<int>(std::ceil(drag.norm() / step)));
  SculptStats total;
  for (int k = 0; k < steps; ++k) {
    SculptInput part = input;
    part.previous_center = from + drag * (static_cast<float>(k) / static_cast<float>(steps));
    part.center = from + drag * (static_cast<float>(k + 1) / static_cast<float>(steps));
    if ((part.previous_center - region.anchor).norm() >= step * 0.999f) {
      // recapture around the brush: the captured core is there
      SculptInput capture = part;
      capture.center = part.previous_center;
      capture.has_previous = false;
      select_sculpt_domain(mesh, capture.center, capture.radius_world, sculpt_domain_);
      sculpt(mesh, sculpt_domain_, BrushTool::kGrab, capture, region, scratch_.sculpt);
      region.anchor = capture.center;
    }
    const std::size_t moved =
        sculpt(mesh, sculpt_domain_, BrushTool::kGrab, part, region, scratch_.sculpt)
            .vertices_moved;
    total.vertices_moved += moved;
    if (!topology || moved == 0) continue;
    // refine the region as it stretches, step by step; the vertices refinement adds there
    // join it, so they follow the rest of the drag
    const int first_new = static_cast<int>(mesh.mesh().n_vertices());
    const BrushSphere ball = select_grab_domain(mesh, region, input.radius_world, domain_);
    result.domain_faces += domain_.faces.size();
    refine(mesh, domain_, ball, detail, result);
    extend_grab_region(mesh, region, first_new);
  }
  if (topology && total.vertices_moved > 0) {
    // and the ball where the brush ends, as every other tool does: the faces the region was
    // dragged onto are under the brush too
    const int first_new = static_cast<int>(mesh.mesh().n_vertices());
    select_sculpt_domain(mesh, input.center, input.radius_world, sculpt_domain_);
    select_subdivision_domain(mesh, sculpt_domain_, options_.domain, domain_);
    result.domain_faces += domain_.faces.size();
    refine(mesh, domain_, BrushSphere{input.center, input.radius_world}, detail, result);
    extend_grab_region(mesh, region, first_new);
  }
  return total;
}

// The faces around the live vertices of `region` and the ball around their bounds grown by
// the brush radius, ascending by handle (the refinement domain of a Grab dab).
BrushSphere Pipeline::select_grab_domain(AdaptiveMesh& mesh, const GrabRegion& region, float radius,
                                         FaceSet& domain) {
  const TriMesh& m = mesh.mesh();
  domain.reset(mesh);
  Aabb box;
  for (VertexHandle v : region.vertices) {
    if (m.status(v).deleted()) continue;
    for (auto f : faces_around(m, v)) domain.insert(mesh, f);
    box.expand(m.point(v));
  }
  std::sort(domain.faces.begin(), domain.faces.end());
  return BrushSphere{box.center(), box.empty() ? 0.0f : box.extent().norm() * 0.5f + radius};
}

}  // namespace sculpt::engine
