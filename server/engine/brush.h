#pragma once
// What a caller asks of the engine: brush settings for a stroke and the dabs along it.
// Plain values, independent of the wire format (proto/ is converted to these in one place,
// server/adapter/), and the checks every caller's values pass (one message per error).

#include <cstdint>

#include "engine/errors.h"
#include "engine/mesh/trimesh.h"

namespace sculpt::engine {

enum class BrushTool : std::uint8_t {
  kDraw,       // displace along the brush area normal
  kClay,       // raise toward a plane above the brush area
  kCrease,     // carve along the normal and pinch toward the centre (sharper falloff)
  kSmooth,     // Laplacian smoothing toward the 1-ring centroid
  kInflate,    // displace along each vertex's own normal
  kFlatten,    // pull toward the brush area plane
  kPinch,      // pull tangentially toward the brush centre
  kGrab,       // move the region grabbed at the first dab with the cursor
  kSnakeHook,  // drag the region under the previous dab to the current one, refining
};
inline constexpr int kBrushToolCount = 9;

enum class DetailMode : std::uint8_t {
  kConstant,       // detail_size is a world length
  kRelative,       // detail_size is in pixels; the dab gives the world size of one pixel
  kBrushRelative,  // detail_size is a fraction of the brush radius
};

struct BrushSettings {
  BrushTool tool = BrushTool::kDraw;
  float radius_world = 0.1f;  // brush sphere radius, world units, > 0
  float strength = 0.5f;      // 0..1
  bool invert = false;  // push instead of pull (meaning per tool; Grab and Snake Hook refuse it)
  DetailMode detail_mode = DetailMode::kConstant;
  float detail_size = 0.01f;               // target edge length; unit per detail_mode, > 0
  bool mirror[3] = {false, false, false};  // X/Y/Z mirror symmetry about the origin planes
  bool topology = true;                    // dynamic topology (subdivide/decimate/relax) on
};

// One dab: either a surface point with its normal, or a ray the engine picks against its
// own mesh (first hit). A ray that misses changes nothing.
struct Dab {
  enum class Kind : std::uint8_t { kSurfacePoint, kRay };
  Kind kind = Kind::kSurfacePoint;
  Vec3 position{0.0f};            // surface point, or ray origin
  Vec3 direction{0.0f};           // surface normal, or ray direction (need not be unit length)
  float pressure = 1.0f;          // 0..1
  float pixel_size_world = 0.0f;  // world size of one pixel at the dab; kRelative needs > 0
};

// The checks of `brush` that need neither the mesh nor a dab, in this order: a known tool
// and detail mode, no invert on Grab or Snake Hook, radius_world finite and > 0, detail_size
// finite and > 0, strength finite and in [0, 1]. kInvalidArgument names the value as the wire does
// ("brush radius must be > 0, got -1"). Sculptor::begin_stroke runs them, then the checks against
// the mesh; the wire adapter runs them to refuse an event before any engine work.
Status check_brush(const BrushSettings& brush);

// The checks of `dab` that need neither the mesh nor its stroke's brush, in this order:
// position finite, direction finite, non-zero and normalizable in float (its squared
// length neither underflows nor overflows), pressure finite and in [0, 1],
// pixel_size_world finite and >= 0. kInvalidArgument names the value as the wire does
// ("dab ray direction must not be zero"). Sculptor::dab runs them, then the checks against
// the brush.
Status check_dab(const Dab& dab);

}  // namespace sculpt::engine
