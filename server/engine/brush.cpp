#include "engine/brush.h"

#include <charconv>
#include <cmath>
#include <string>

namespace sculpt::engine {
namespace {

// Shortest text that reads back as `v` ("0.1", "-1"), non-finite values as proto3 JSON
// writes them ("NaN", "Infinity"), so a message quotes what the stroke file says.
std::string number(float v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "Infinity" : "-Infinity";
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

// "(x, y, z)"
// note: appended, not `"(" + number(...)`, which GCC 12 flags with a false -Wrestrict once
// inlined (GCC bug 105329)
std::string triple(const Vec3& v) {
  std::string s = "(";
  s += number(v[0]);
  s += ", ";
  s += number(v[1]);
  s += ", ";
  s += number(v[2]);
  s += ")";
  return s;
}

Status check_finite(float v, const char* what) {
  if (std::isfinite(v)) return Status::ok();
  return invalid_argument(std::string(what) + " must be finite, got " + number(v));
}

Status check_unit_interval(float v, const char* what) {
  if (Status s = check_finite(v, what); !s) return s;
  if (v >= 0.0f && v <= 1.0f) return Status::ok();
  return invalid_argument(std::string(what) + " must be in [0, 1], got " + number(v));
}

Status check_positive(float v, const char* what) {
  if (Status s = check_finite(v, what); !s) return s;
  if (v > 0.0f) return Status::ok();
  return invalid_argument(std::string(what) + " must be > 0, got " + number(v));
}

Status check_point(const Vec3& v, const char* what) {
  if (std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2])) return Status::ok();
  return invalid_argument(std::string(what) + " must be finite, got " + triple(v));
}

// A direction the pipeline can normalize in float: finite, not zero, its squared length
// neither underflowing nor overflowing.
Status check_direction(const Vec3& v, const char* what) {
  if (Status s = check_point(v, what); !s) return s;
  if (v == Vec3(0.0f)) return invalid_argument(std::string(what) + " must not be zero");
  const float n2 = v.sqrnorm();
  if (!(n2 > 0.0f) || !std::isfinite(n2))
    return invalid_argument(std::string(what) + " cannot be normalized, got " + triple(v));
  return Status::ok();
}

}  // namespace

Status check_brush(const BrushSettings& b) {
  if (static_cast<int>(b.tool) >= kBrushToolCount) return invalid_argument("unknown brush tool");
  if (b.invert && (b.tool == BrushTool::kGrab || b.tool == BrushTool::kSnakeHook))
    return invalid_argument(
        "invert is not defined for Grab and Snake Hook (they follow the cursor)");
  if (static_cast<int>(b.detail_mode) > static_cast<int>(DetailMode::kBrushRelative))
    return invalid_argument("unknown detail mode");
  if (Status s = check_positive(b.radius_world, "brush radius"); !s) return s;
  if (Status s = check_positive(b.detail_size, "brush detail size"); !s) return s;
  return check_unit_interval(b.strength, "brush strength");
}

Status check_dab(const Dab& d) {
  const bool ray = d.kind == Dab::Kind::kRay;
  if (Status s = check_point(d.position, ray ? "dab ray origin" : "dab position"); !s) return s;
  if (Status s = check_direction(d.direction, ray ? "dab ray direction" : "dab normal"); !s)
    return s;
  if (Status s = check_unit_interval(d.pressure, "dab pressure"); !s) return s;
  if (Status s = check_finite(d.pixel_size_world, "dab pixel size"); !s) return s;
  if (d.pixel_size_world < 0.0f)
    return invalid_argument("dab pixel size must be >= 0, got " + number(d.pixel_size_world));
  return Status::ok();
}

}  // namespace sculpt::engine
