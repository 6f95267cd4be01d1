#pragma once
// Stroke files: JSON Lines, one sculpt.v1.StrokeEvent per line in the proto3 JSON mapping
// (docs/stroke-files.md). Blank lines and lines whose first non-blank character is '#' are
// skipped. This is the one place where wire messages become engine values (to_engine).
//
// Every error names the file and the 1-based line: "strokes.jsonl:17: brush radius must be
// > 0, got -1".

#include <string>
#include <string_view>
#include <vector>

#include "engine/brush.h"
#include "engine/errors.h"
#include "sculpt/v1/sculpt.pb.h"

namespace sculpt::replay {

// One event of a stroke file and the 1-based line it came from.
struct StrokeFileEvent {
  v1::StrokeEvent event;
  int line = 0;
};

struct StrokeFile {
  std::string path;  // as given; used in messages
  std::vector<StrokeFileEvent> events;
};

// Reads and validates the stroke file at `path` into `out` (replacing its contents). Every
// line must parse as a StrokeEvent with exactly one event set (unknown fields rejected), and
// every begin / dab must convert with to_engine. Event order (a dab outside a stroke, undo
// inside one) is the engine's to judge at replay. Returns not_found when the file cannot be
// opened and invalid_argument, prefixed "path:line: ", for the first bad line.
engine::Status read_stroke_file(const std::string& path, StrokeFile& out);

// As read_stroke_file, on text already in memory; `name` is used in messages.
engine::Status parse_stroke_text(std::string_view text, std::string_view name, StrokeFile& out);

// Parses one non-blank, non-comment line into `out` and validates it as above. The message
// of an error carries no location (callers prefix it).
engine::Status parse_stroke_line(std::string_view line, v1::StrokeEvent& out);

// Wire -> engine. Rejects with invalid_argument: an unspecified or unknown enum value, a
// non-finite number, radius <= 0, detail_size <= 0, strength outside [0, 1]. Unset
// strength means 0.5, unset topology means on. The message carries no location.
engine::Status to_engine(const v1::BrushSettings& in, engine::BrushSettings& out);

// Wire -> engine. Rejects with invalid_argument: no `at` (point or ray), a non-finite
// number, a zero normal or ray direction, pressure outside [0, 1], a negative
// pixel_size_world. Unset pressure means 1. Whether pixel_size_world is required (relative
// detail) depends on the stroke's brush and is checked by the engine.
engine::Status to_engine(const v1::Dab& in, engine::Dab& out);

// One line of a stroke file for `event` (proto3 JSON, camelCase names, no trailing
// newline). Round-trips through parse_stroke_line.
std::string to_json_line(const v1::StrokeEvent& event);

// "path:line: message" with the code of `status` kept.
engine::Status at_line(std::string_view path, int line, const engine::Status& status);

}  // namespace sculpt::replay
