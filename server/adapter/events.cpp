#include "adapter/events.h"

namespace sculpt::adapter {
namespace {

// check_event as the parser's per-line judgement
bool check_parsed(const v1::StrokeEvent& event, std::string* error) {
  const engine::Status s = check_event(event);
  if (!s && error) *error = s.message();
  return s.is_ok();
}

engine::Status from_wire(const wire::StrokeFileStatus& s) {
  switch (s.code) {
    case wire::StrokeFileStatus::Code::kOk:
      break;
    case wire::StrokeFileStatus::Code::kCannotRead:
      return engine::not_found(s.message);
    case wire::StrokeFileStatus::Code::kBadLine:
      return engine::invalid_argument(s.message);
  }
  return engine::Status::ok();
}

}  // namespace

engine::Status to_engine(const v1::BrushSettings& in, engine::BrushSettings& out) {
  engine::BrushSettings b;
  switch (in.tool()) {
    case v1::BRUSH_TOOL_DRAW:
      b.tool = engine::BrushTool::kDraw;
      break;
    case v1::BRUSH_TOOL_CLAY:
      b.tool = engine::BrushTool::kClay;
      break;
    case v1::BRUSH_TOOL_CREASE:
      b.tool = engine::BrushTool::kCrease;
      break;
    case v1::BRUSH_TOOL_SMOOTH:
      b.tool = engine::BrushTool::kSmooth;
      break;
    case v1::BRUSH_TOOL_INFLATE:
      b.tool = engine::BrushTool::kInflate;
      break;
    case v1::BRUSH_TOOL_FLATTEN:
      b.tool = engine::BrushTool::kFlatten;
      break;
    case v1::BRUSH_TOOL_PINCH:
      b.tool = engine::BrushTool::kPinch;
      break;
    case v1::BRUSH_TOOL_GRAB:
      b.tool = engine::BrushTool::kGrab;
      break;
    case v1::BRUSH_TOOL_SNAKE_HOOK:
      b.tool = engine::BrushTool::kSnakeHook;
      break;
    case v1::BRUSH_TOOL_UNSPECIFIED:
      return engine::invalid_argument("brush tool is unspecified");
    default:
      return engine::invalid_argument("brush tool " + std::to_string(static_cast<int>(in.tool())) +
                                      " is unknown");
  }
  switch (in.detail_mode()) {
    case v1::DETAIL_MODE_CONSTANT:
      b.detail_mode = engine::DetailMode::kConstant;
      break;
    case v1::DETAIL_MODE_RELATIVE:
      b.detail_mode = engine::DetailMode::kRelative;
      break;
    case v1::DETAIL_MODE_BRUSH_RELATIVE:
      b.detail_mode = engine::DetailMode::kBrushRelative;
      break;
    case v1::DETAIL_MODE_UNSPECIFIED:
      return engine::invalid_argument("brush detail mode is unspecified");
    default:
      return engine::invalid_argument("brush detail mode " +
                                      std::to_string(static_cast<int>(in.detail_mode())) +
                                      " is unknown");
  }
  b.radius_world = in.radius();
  b.detail_size = in.detail_size();
  // note: the defaults of unset optional fields are the wire's (sculpt.proto), not the
  // engine struct's
  b.strength = in.has_strength() ? in.strength() : 0.5f;
  b.invert = in.invert();
  b.mirror[0] = in.mirror_x();
  b.mirror[1] = in.mirror_y();
  b.mirror[2] = in.mirror_z();
  b.topology = in.has_topology() ? in.topology() : true;
  if (engine::Status s = engine::check_brush(b); !s) return s;
  out = b;
  return engine::Status::ok();
}

engine::Status to_engine(const v1::StrokeBegin& in, engine::BrushSettings& out) {
  if (!in.has_brush()) return engine::invalid_argument("begin has no brush");
  return to_engine(in.brush(), out);
}

engine::Status to_engine(const v1::Dab& in, engine::Dab& out) {
  engine::Dab d;
  const auto vec3 = [](const v1::Vec3& v) { return engine::Vec3(v.x(), v.y(), v.z()); };
  switch (in.at_case()) {
    case v1::Dab::kPoint:
      d.kind = engine::Dab::Kind::kSurfacePoint;
      d.position = vec3(in.point().position());
      d.direction = vec3(in.point().normal());
      break;
    case v1::Dab::kRay:
      d.kind = engine::Dab::Kind::kRay;
      d.position = vec3(in.ray().origin());
      d.direction = vec3(in.ray().direction());
      break;
    case v1::Dab::AT_NOT_SET:
      return engine::invalid_argument("dab has neither a point nor a ray");
  }
  d.pressure = in.has_pressure() ? in.pressure() : 1.0f;
  d.pixel_size_world = in.pixel_size_world();
  if (engine::Status s = engine::check_dab(d); !s) return s;
  out = d;
  return engine::Status::ok();
}

engine::Status check_event(const v1::StrokeEvent& event) {
  switch (event.event_case()) {
    case v1::StrokeEvent::kBegin: {
      engine::BrushSettings brush;
      return to_engine(event.begin(), brush);
    }
    case v1::StrokeEvent::kDab: {
      engine::Dab dab;
      return to_engine(event.dab(), dab);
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

engine::Status read_stroke_file(const std::string& path, wire::StrokeFile& out) {
  return from_wire(wire::read_stroke_file(path, out, check_parsed));
}

engine::Status parse_stroke_text(std::string_view text, std::string_view name,
                                 wire::StrokeFile& out) {
  return from_wire(wire::parse_stroke_text(text, name, out, check_parsed));
}

engine::Status parse_stroke_line(std::string_view line, v1::StrokeEvent& out) {
  std::string error;
  if (!wire::parse_stroke_line(line, out, &error)) return engine::invalid_argument(error);
  return check_event(out);
}

engine::Status at_line(std::string_view path, int line, const engine::Status& status) {
  return {status.code(), wire::at_line(path, line, status.message())};
}

engine::Status apply_event(engine::Sculptor& sculptor, engine::StrokeKey key,
                           const v1::StrokeEvent& event) {
  switch (event.event_case()) {
    case v1::StrokeEvent::kBegin: {
      engine::BrushSettings brush;
      if (engine::Status st = to_engine(event.begin(), brush); !st) return st;
      return sculptor.begin_stroke(brush, key);
    }
    case v1::StrokeEvent::kDab: {
      engine::Dab dab;
      if (engine::Status st = to_engine(event.dab(), dab); !st) return st;
      return sculptor.dab(dab, nullptr, key);
    }
    case v1::StrokeEvent::kEnd:
      return sculptor.end_stroke(key);
    case v1::StrokeEvent::kUndo:
      return sculptor.undo();
    case v1::StrokeEvent::kRedo:
      return sculptor.redo();
    case v1::StrokeEvent::EVENT_NOT_SET:
      break;
  }
  return check_event(event);  // the one message for an empty event
}

}  // namespace sculpt::adapter
