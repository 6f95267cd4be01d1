#include "load/strokes.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "lib/events.h"

namespace sculpt::load {

namespace v1 = sculpt::v1;

namespace {

std::uint64_t splitmix64(std::uint64_t& x) {
  std::uint64_t z = (x += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

struct V3 {
  double x = 0, y = 0, z = 0;
};
V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
V3 operator*(double s, V3 a) { return {s * a.x, s * a.y, s * a.z}; }
double dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
V3 cross(V3 a, V3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
V3 normalized(V3 a) {
  const double n = std::sqrt(dot(a, a));
  return n > 0 ? (1.0 / n) * a : V3{0, 0, 1};
}
v1::Vec3 to_vec3(V3 a) {
  return client::vec3(static_cast<float>(a.x), static_cast<float>(a.y), static_cast<float>(a.z));
}

// Uniform on the unit sphere.
V3 random_direction(Rng& rng) {
  const double z = rng.uniform(-1.0, 1.0);
  const double phi = rng.uniform(0.0, 2.0 * std::numbers::pi);
  const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
  return {r * std::cos(phi), r * std::sin(phi), z};
}

// A unit vector orthogonal to unit `p`, uniform in angle.
V3 random_tangent(Rng& rng, V3 p) {
  const V3 helper = std::fabs(p.z) < 0.9 ? V3{0, 0, 1} : V3{1, 0, 0};
  const V3 u = normalized(cross(p, helper));
  const V3 w = cross(p, u);
  const double a = rng.uniform(0.0, 2.0 * std::numbers::pi);
  return std::cos(a) * u + std::sin(a) * w;
}

// Tool weights of the default mix: mostly the displacing brushes, some smoothing.
double tool_weight(v1::BrushTool tool) {
  switch (tool) {
    case v1::BRUSH_TOOL_DRAW:
      return 3.0;
    case v1::BRUSH_TOOL_CLAY:
    case v1::BRUSH_TOOL_SMOOTH:
      return 1.5;
    default:
      return 1.0;
  }
}

}  // namespace

Rng::Rng(std::uint64_t seed) {
  for (std::uint64_t& s : s_) s = splitmix64(seed);
}

std::uint64_t Rng::next() {
  const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
  const std::uint64_t t = s_[1] << 17;
  s_[2] ^= s_[0];
  s_[3] ^= s_[1];
  s_[1] ^= s_[2];
  s_[0] ^= s_[3];
  s_[2] ^= t;
  s_[3] = rotl(s_[3], 45);
  return result;
}

double Rng::uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }

double Rng::uniform(double lo, double hi) { return hi <= lo ? lo : lo + (hi - lo) * uniform(); }

std::uint64_t Rng::between(std::uint64_t lo, std::uint64_t hi) {
  if (hi <= lo) return lo;
  const std::uint64_t span = hi - lo + 1;
  // note: the modulo bias is below 2^-40 for the spans used here
  return lo + (span == 0 ? next() : next() % span);
}

std::uint64_t client_seed(std::uint64_t seed, std::uint64_t index) {
  std::uint64_t x = seed;
  const std::uint64_t a = splitmix64(x);
  x = a ^ (index * 0xd1b54a32d192ed03ull);
  return splitmix64(x);
}

StrokeGenerator::StrokeGenerator(std::uint64_t seed, const StrokeOptions& options)
    : rng_(seed), options_(options) {}

v1::BrushTool StrokeGenerator::pick_tool() {
  double total = 0.0;
  for (const v1::BrushTool t : options_.tools) total += tool_weight(t);
  double x = rng_.uniform(0.0, total);
  for (const v1::BrushTool t : options_.tools) {
    x -= tool_weight(t);
    if (x < 0.0) return t;
  }
  return options_.tools.back();
}

PlannedStroke StrokeGenerator::next() {
  PlannedStroke s;
  // the brush
  const v1::BrushTool tool = pick_tool();
  const double radius =
      std::exp(rng_.uniform(std::log(options_.radius.min), std::log(options_.radius.max)));
  double strength = rng_.uniform(0.2, 0.6);
  if (tool == v1::BRUSH_TOOL_SMOOTH) strength = rng_.uniform(0.3, 0.8);
  // note: inflate grows the surface fastest; keep it gentle so long runs stay on the grid
  if (tool == v1::BRUSH_TOOL_INFLATE) strength = rng_.uniform(0.1, 0.3);
  const double detail =
      radius * rng_.uniform(options_.detail_per_radius.min, options_.detail_per_radius.max);
  s.brush = client::make_brush(tool, static_cast<float>(radius), static_cast<float>(detail),
                               static_cast<float>(strength));
  // note: Grab and Snake Hook refuse invert
  if (tool != v1::BRUSH_TOOL_SMOOTH && tool != v1::BRUSH_TOOL_GRAB &&
      tool != v1::BRUSH_TOOL_SNAKE_HOOK && rng_.uniform() < 0.2)
    s.brush.set_invert(true);

  // the path: a slowly turning walk on the unit sphere
  const auto n =
      static_cast<int>(rng_.between(static_cast<std::uint64_t>(options_.dabs_per_stroke.min),
                                    static_cast<std::uint64_t>(options_.dabs_per_stroke.max)));
  const double step =
      radius * rng_.uniform(options_.spacing_per_radius.min, options_.spacing_per_radius.max);
  V3 p = random_direction(rng_);
  V3 h = random_tangent(rng_, p);
  double curvature = rng_.uniform(-2.0, 2.0);  // turn per unit of path length, radians
  const double pressure_peak = rng_.uniform(0.6, 1.0);
  s.dabs.reserve(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double t = (i + 0.5) / n;
    // pressure rises and falls over the stroke, with a little jitter
    const double pressure = std::clamp(
        pressure_peak * (0.35 + 0.65 * std::sin(std::numbers::pi * t)) + rng_.uniform(-0.05, 0.05),
        0.05, 1.0);
    if (options_.dab_kind == DabKind::kRay) {
      s.dabs.push_back(client::make_ray_dab(to_vec3(kRayOriginRadius * p), to_vec3(-1.0 * p), 0,
                                            static_cast<float>(pressure)));
    } else {
      s.dabs.push_back(client::make_dab(to_vec3(p), to_vec3(p), 0, static_cast<float>(pressure)));
    }
    // advance along the great circle through p in direction h, then turn h about p
    const V3 p_next = std::cos(step) * p + std::sin(step) * h;
    const V3 h_next = std::cos(step) * h + (-std::sin(step)) * p;
    p = normalized(p_next);
    curvature = std::clamp(curvature + rng_.uniform(-0.5, 0.5), -4.0, 4.0);
    const double turn = curvature * step;
    const V3 side = cross(p, h_next);
    h = normalized(std::cos(turn) * h_next + std::sin(turn) * side);
    h = normalized(h + (-dot(h, p)) * p);  // keep it tangent despite rounding
  }
  s.pause_ms = rng_.uniform(options_.pause_ms.min, options_.pause_ms.max);
  return s;
}

}  // namespace sculpt::load
