#include "lib/events.h"

namespace sculpt::client {

namespace v1 = sculpt::v1;

v1::Vec3 vec3(float x, float y, float z) {
  v1::Vec3 v;
  v.set_x(x);
  v.set_y(y);
  v.set_z(z);
  return v;
}

v1::BrushSettings make_brush(v1::BrushTool tool, float radius, float detail_size, float strength) {
  v1::BrushSettings b;
  b.set_tool(tool);
  b.set_radius(radius);
  b.set_strength(strength);
  b.set_detail_mode(v1::DETAIL_MODE_CONSTANT);
  b.set_detail_size(detail_size);
  return b;
}

v1::StrokeEvent make_begin(const v1::BrushSettings& brush, std::uint64_t stroke_id) {
  v1::StrokeEvent e;
  e.mutable_begin()->set_stroke_id(stroke_id);
  *e.mutable_begin()->mutable_brush() = brush;
  return e;
}

v1::StrokeEvent make_dab(const v1::Vec3& position, const v1::Vec3& normal, std::uint64_t client_seq,
                         float pressure) {
  v1::StrokeEvent e;
  v1::Dab* dab = e.mutable_dab();
  *dab->mutable_point()->mutable_position() = position;
  *dab->mutable_point()->mutable_normal() = normal;
  dab->set_pressure(pressure);
  dab->set_client_seq(client_seq);
  return e;
}

v1::StrokeEvent make_ray_dab(const v1::Vec3& origin, const v1::Vec3& direction,
                             std::uint64_t client_seq, float pressure) {
  v1::StrokeEvent e;
  v1::Dab* dab = e.mutable_dab();
  *dab->mutable_ray()->mutable_origin() = origin;
  *dab->mutable_ray()->mutable_direction() = direction;
  dab->set_pressure(pressure);
  dab->set_client_seq(client_seq);
  return e;
}

v1::StrokeEvent make_end() {
  v1::StrokeEvent e;
  e.mutable_end();
  return e;
}

v1::StrokeEvent make_undo() {
  v1::StrokeEvent e;
  e.mutable_undo();
  return e;
}

v1::StrokeEvent make_redo() {
  v1::StrokeEvent e;
  e.mutable_redo();
  return e;
}

}  // namespace sculpt::client
