#include "replay/stroke_file.h"

#include <google/protobuf/util/json_util.h>

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

namespace sculpt::replay {
namespace {

// Shortest text that reads back as `v` ("0.1", "-1", "nan", "inf").
std::string number(float v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "Infinity" : "-Infinity";
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

engine::Status check_finite(float v, const char* what) {
  if (std::isfinite(v)) return engine::Status::ok();
  return engine::invalid_argument(std::string(what) + " must be finite, got " + number(v));
}

engine::Status check_unit_interval(float v, const char* what) {
  if (auto s = check_finite(v, what); !s) return s;
  if (v >= 0.0f && v <= 1.0f) return engine::Status::ok();
  return engine::invalid_argument(std::string(what) + " must be in [0, 1], got " + number(v));
}

engine::Status check_positive(float v, const char* what) {
  if (auto s = check_finite(v, what); !s) return s;
  if (v > 0.0f) return engine::Status::ok();
  return engine::invalid_argument(std::string(what) + " must be > 0, got " + number(v));
}

engine::Status to_vec3(const v1::Vec3& in, const char* what, engine::Vec3& out) {
  if (!std::isfinite(in.x()) || !std::isfinite(in.y()) || !std::isfinite(in.z())) {
    return engine::invalid_argument(std::string(what) + " must be finite, got (" +
                                    number(in.x()) + ", " + number(in.y()) + ", " +
                                    number(in.z()) + ")");
  }
  out = engine::Vec3(in.x(), in.y(), in.z());
  return engine::Status::ok();
}

// A direction the engine can normalize in float: not zero, its squared length neither
// underflowing nor overflowing.
engine::Status to_direction(const v1::Vec3& in, const char* what, engine::Vec3& out) {
  if (auto s = to_vec3(in, what, out); !s) return s;
  if (out == engine::Vec3(0.0f)) return engine::invalid_argument(std::string(what) + " must not be zero");
  const float n2 = out.sqrnorm();
  if (!(n2 > 0.0f) || !std::isfinite(n2)) {
    return engine::invalid_argument(std::string(what) + " cannot be normalized, got (" +
                                    number(in.x()) + ", " + number(in.y()) + ", " +
                                    number(in.z()) + ")");
  }
  return engine::Status::ok();
}

// Protobuf's parse messages may go on with a copy of the input and a caret under the
// error; keep the first line, the diagnosis.
std::string first_line(std::string s) {
  if (const std::size_t eol = s.find_first_of("\r\n"); eol != std::string::npos) s.resize(eol);
  while (!s.empty() && (s.back() == ' ' || s.back() == '.')) s.pop_back();
  return s;
}

std::string_view trim(std::string_view s) {
  const auto is_space = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; };
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

}  // namespace

engine::Status to_engine(const v1::BrushSettings& in, engine::BrushSettings& out) {
  engine::BrushSettings b;
  switch (in.tool()) {
    case v1::BRUSH_TOOL_DRAW: b.tool = engine::BrushTool::kDraw; break;
    case v1::BRUSH_TOOL_CLAY: b.tool = engine::BrushTool::kClay; break;
    case v1::BRUSH_TOOL_CREASE: b.tool = engine::BrushTool::kCrease; break;
    case v1::BRUSH_TOOL_SMOOTH: b.tool = engine::BrushTool::kSmooth; break;
    case v1::BRUSH_TOOL_INFLATE: b.tool = engine::BrushTool::kInflate; break;
    case v1::BRUSH_TOOL_FLATTEN: b.tool = engine::BrushTool::kFlatten; break;
    case v1::BRUSH_TOOL_PINCH: b.tool = engine::BrushTool::kPinch; break;
    case v1::BRUSH_TOOL_GRAB: b.tool = engine::BrushTool::kGrab; break;
    case v1::BRUSH_TOOL_SNAKE_HOOK: b.tool = engine::BrushTool::kSnakeHook; break;
    case v1::BRUSH_TOOL_UNSPECIFIED:
      return engine::invalid_argument("brush tool is unspecified");
    default:
      return engine::invalid_argument("brush tool " + std::to_string(static_cast<int>(in.tool())) +
                                      " is unknown");
  }
  switch (in.detail_mode()) {
    case v1::DETAIL_MODE_CONSTANT: b.detail_mode = engine::DetailMode::kConstant; break;
    case v1::DETAIL_MODE_RELATIVE: b.detail_mode = engine::DetailMode::kRelative; break;
    case v1::DETAIL_MODE_BRUSH_RELATIVE: b.detail_mode = engine::DetailMode::kBrushRelative; break;
    case v1::DETAIL_MODE_UNSPECIFIED:
      return engine::invalid_argument("brush detail mode is unspecified");
    default:
      return engine::invalid_argument("brush detail mode " +
                                      std::to_string(static_cast<int>(in.detail_mode())) +
                                      " is unknown");
  }
  if (auto s = check_positive(in.radius(), "brush radius"); !s) return s;
  b.radius_world = in.radius();
  if (auto s = check_positive(in.detail_size(), "brush detail size"); !s) return s;
  b.detail_size = in.detail_size();
  // note: the defaults of unset optional fields are the wire's (sculpt.proto), not the
  // engine struct's
  b.strength = 0.5f;
  if (in.has_strength()) {
    if (auto s = check_unit_interval(in.strength(), "brush strength"); !s) return s;
    b.strength = in.strength();
  }
  b.invert = in.invert();
  b.mirror[0] = in.mirror_x();
  b.mirror[1] = in.mirror_y();
  b.mirror[2] = in.mirror_z();
  b.topology = in.has_topology() ? in.topology() : true;
  out = b;
  return engine::Status::ok();
}

engine::Status to_engine(const v1::Dab& in, engine::Dab& out) {
  engine::Dab d;
  switch (in.at_case()) {
    case v1::Dab::kPoint:
      d.kind = engine::Dab::Kind::kSurfacePoint;
      if (auto s = to_vec3(in.point().position(), "dab position", d.position); !s) return s;
      if (auto s = to_direction(in.point().normal(), "dab normal", d.direction); !s) return s;
      break;
    case v1::Dab::kRay:
      d.kind = engine::Dab::Kind::kRay;
      if (auto s = to_vec3(in.ray().origin(), "dab ray origin", d.position); !s) return s;
      if (auto s = to_direction(in.ray().direction(), "dab ray direction", d.direction); !s) return s;
      break;
    case v1::Dab::AT_NOT_SET:
      return engine::invalid_argument("dab has neither a point nor a ray");
  }
  d.pressure = 1.0f;
  if (in.has_pressure()) {
    if (auto s = check_unit_interval(in.pressure(), "dab pressure"); !s) return s;
    d.pressure = in.pressure();
  }
  if (auto s = check_finite(in.pixel_size_world(), "dab pixel size"); !s) return s;
  if (in.pixel_size_world() < 0.0f) {
    return engine::invalid_argument("dab pixel size must be >= 0, got " +
                                    number(in.pixel_size_world()));
  }
  d.pixel_size_world = in.pixel_size_world();
  out = d;
  return engine::Status::ok();
}

engine::Status parse_stroke_line(std::string_view line, v1::StrokeEvent& out) {
  out.Clear();
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;  // a misspelt field must not pass silently
  const auto st = google::protobuf::util::JsonStringToMessage(
      google::protobuf::StringPiece(line.data(), line.size()), &out, options);
  if (!st.ok()) {
    const auto m = st.message();
    return engine::invalid_argument("cannot parse stroke event: " +
                                    first_line(std::string(m.data(), m.size())));
  }
  switch (out.event_case()) {
    case v1::StrokeEvent::kBegin: {
      if (!out.begin().has_brush()) return engine::invalid_argument("begin has no brush");
      engine::BrushSettings brush;
      return to_engine(out.begin().brush(), brush);
    }
    case v1::StrokeEvent::kDab: {
      engine::Dab dab;
      return to_engine(out.dab(), dab);
    }
    case v1::StrokeEvent::kEnd:
    case v1::StrokeEvent::kUndo:
    case v1::StrokeEvent::kRedo:
      return engine::Status::ok();
    case v1::StrokeEvent::EVENT_NOT_SET:
      break;
  }
  return engine::invalid_argument("stroke event has none of begin, dab, end, undo, redo");
}

engine::Status parse_stroke_text(std::string_view text, std::string_view name, StrokeFile& out) {
  out.path = std::string(name);
  out.events.clear();
  // a UTF-8 byte order mark is not part of the first line
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  int line_number = 0;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t eol = std::min(text.find('\n', pos), text.size());
    const std::string_view line = trim(text.substr(pos, eol - pos));
    ++line_number;
    pos = eol + 1;
    if (line.empty() || line.front() == '#') continue;
    StrokeFileEvent ev;
    ev.line = line_number;
    if (auto s = parse_stroke_line(line, ev.event); !s) return at_line(name, line_number, s);
    out.events.push_back(std::move(ev));
  }
  return engine::Status::ok();
}

engine::Status read_stroke_file(const std::string& path, StrokeFile& out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return engine::not_found(path + ": cannot open stroke file");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return engine::not_found(path + ": cannot read stroke file");
  return parse_stroke_text(text.str(), path, out);
}

std::string to_json_line(const v1::StrokeEvent& event) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = false;
  options.preserve_proto_field_names = false;
  std::string line;
  const auto st = google::protobuf::util::MessageToJsonString(event, &line, options);
  // note: printing a valid message cannot fail; an empty line would be a bug, not input
  return st.ok() ? line : std::string();
}

engine::Status at_line(std::string_view path, int line, const engine::Status& status) {
  return {status.code(), std::string(path) + ":" + std::to_string(line) + ": " + status.message()};
}

}  // namespace sculpt::replay
