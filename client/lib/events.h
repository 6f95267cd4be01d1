#pragma once
// Builders for the stroke events a client sends (proto/sculpt/v1/sculpt.proto), so the CLI,
// the load generator and the tests spell a begin or a dab the same way. Plain value
// builders: no validation (the server validates; tests send bad values on purpose).

#include <cstdint>

#include "sculpt/v1/sculpt.pb.h"

namespace sculpt::client {

sculpt::v1::Vec3 vec3(float x, float y, float z);

// Brush settings: `tool`, `radius` (world units), `detail_size` in DETAIL_MODE_CONSTANT
// (world units), `strength` 0..1.
sculpt::v1::BrushSettings make_brush(sculpt::v1::BrushTool tool, float radius, float detail_size,
                                     float strength = 0.5f);

sculpt::v1::StrokeEvent make_begin(const sculpt::v1::BrushSettings& brush,
                                   std::uint64_t stroke_id = 0);
// A surface-point dab; Dab.client_seq is set to `client_seq` (echoed in Delta.dabs).
sculpt::v1::StrokeEvent make_dab(const sculpt::v1::Vec3& position, const sculpt::v1::Vec3& normal,
                                 std::uint64_t client_seq = 0, float pressure = 1.0f);
// A pick-ray dab.
sculpt::v1::StrokeEvent make_ray_dab(const sculpt::v1::Vec3& origin,
                                     const sculpt::v1::Vec3& direction,
                                     std::uint64_t client_seq = 0, float pressure = 1.0f);
sculpt::v1::StrokeEvent make_end();
sculpt::v1::StrokeEvent make_undo();
sculpt::v1::StrokeEvent make_redo();

}  // namespace sculpt::client
