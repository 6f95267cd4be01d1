#pragma once
// The wire -> engine adapter for stroke events: what a sculpt.v1 message asks of the
// engine, as engine values. The live session and the offline runner both convert here, so
// a message means the same thing over the network and in a stroke file.
//
// Each error has one message, from one place: what is the wire's (an unspecified or
// unknown enum value, a dab with neither a point nor a ray, a begin without a brush, an
// event with no case set) is refused here; what is the value's (a non-finite number,
// radius <= 0, a zero normal, ...) by the engine's own checks (engine/brush.h), which
// Sculptor runs again as its boundary guard. Messages carry no location.

#include <string>
#include <string_view>

#include "engine/brush.h"
#include "engine/errors.h"
#include "engine/sculptor.h"
#include "sculpt/v1/sculpt.pb.h"
#include "wire/stroke_file.h"

namespace sculpt::adapter {

// Wire -> engine, then engine::check_brush. Unset strength means 0.5, unset topology
// means on (the wire's defaults, sculpt.proto). kInvalidArgument: an unspecified or
// unknown tool or detail mode, or what check_brush refuses. `out` is set only on success.
engine::Status to_engine(const v1::BrushSettings& in, engine::BrushSettings& out);

// As above for a begin: kInvalidArgument "begin has no brush" when it has none.
engine::Status to_engine(const v1::StrokeBegin& in, engine::BrushSettings& out);

// Wire -> engine, then engine::check_dab. Unset pressure means 1. kInvalidArgument: no
// `at` (point or ray), or what check_dab refuses. Whether pixel_size_world is required
// (relative detail) depends on the stroke's brush and is judged by Sculptor::dab. `out` is
// set only on success.
engine::Status to_engine(const v1::Dab& in, engine::Dab& out);

// Every check an event can be judged on alone (no mesh, no stroke state): a begin and a
// dab convert as above; end, undo and redo pass; an event with no case set is
// kInvalidArgument "stroke event has none of begin, dab, end, undo, redo". Order (a dab
// outside a stroke, undo inside one) is the engine's to judge when it is applied.
engine::Status check_event(const v1::StrokeEvent& event);

// Applies `event` to `sculptor` as stroke `key` (a begin, dab or end; undo and redo are the
// sculptor's): converted as above, then the engine's own checks. The live session and the
// replay of a session's log (replay/log_replay.h) apply events here alike.
engine::Status apply_event(engine::Sculptor& sculptor, engine::StrokeKey key,
                           const v1::StrokeEvent& event);

// A stroke file read with the one parser (wire/stroke_file.h) and every event checked with
// check_event: not_found when the file cannot be read, invalid_argument "path:line: ..." for
// the first bad line. Nothing is applied.
engine::Status read_stroke_file(const std::string& path, wire::StrokeFile& out);

// As read_stroke_file, on text already in memory; `name` is used in messages.
engine::Status parse_stroke_text(std::string_view text, std::string_view name,
                                 wire::StrokeFile& out);

// One line of a stroke file, parsed and checked as above; the message carries no location.
engine::Status parse_stroke_line(std::string_view line, v1::StrokeEvent& out);

// "path:line: message" with the code of `status` kept.
engine::Status at_line(std::string_view path, int line, const engine::Status& status);

}  // namespace sculpt::adapter
