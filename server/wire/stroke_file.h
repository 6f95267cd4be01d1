#pragma once
// Stroke files: JSON Lines, one sculpt.v1.StrokeEvent per line in the proto3 JSON mapping
// (docs/stroke-files.md). The one parser of the format: the offline runner (through
// adapter/events.h, which adds the engine's checks) and the client CLI both read with it.
// Protobuf only, no engine: a client links it without the engine.
//
// Blank lines and lines whose first non-blank character is '#' are skipped; a UTF-8 byte
// order mark before the first line is ignored. Every other line must parse as a
// StrokeEvent with exactly one event set; unknown fields are rejected. The values in the
// events (radius > 0, a dab's point or ray, ...) are not judged here:
// adapter::check_event judges them for the engine, and a server judges what a client sends.

#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "sculpt/v1/sculpt.pb.h"

namespace sculpt::wire {

// One event of a stroke file and the 1-based line it came from.
struct StrokeFileEvent {
  v1::StrokeEvent event;
  int line = 0;
};

struct StrokeFile {
  std::string path;  // as given; used in messages
  std::vector<StrokeFileEvent> events;
};

// Why reading failed. Every message names the file: "PATH: cannot open stroke file: why"
// (kCannotRead) or "PATH:LINE: cannot parse stroke event: why" (kBadLine).
struct StrokeFileStatus {
  enum class Code { kOk, kCannotRead, kBadLine };
  Code code = Code::kOk;
  std::string message;
  explicit operator bool() const { return code == Code::kOk; }
};

// A caller's judgement of one parsed event: false with a message (no location) in *error
// makes its line a bad line. Lets a reader add its checks without a second pass, so the
// first bad line of a file is reported whatever is wrong with it.
using EventCheck = std::function<bool(const v1::StrokeEvent& event, std::string* error)>;

// Reads the stroke file at `path` into `out` (replacing its contents); stops at the first
// bad line: one that does not parse, or that `check` (when set) refuses.
StrokeFileStatus read_stroke_file(const std::string& path, StrokeFile& out,
                                  const EventCheck& check = {});

// As read_stroke_file, on text already in memory; `name` is used in messages.
StrokeFileStatus parse_stroke_text(std::string_view text, std::string_view name, StrokeFile& out,
                                   const EventCheck& check = {});

// Parses one non-blank, non-comment line into `out`. False with a message without a
// location in *error (callers prefix it).
bool parse_stroke_line(std::string_view line, v1::StrokeEvent& out, std::string* error);

// One line of a stroke file for `event` (proto3 JSON, camelCase names, no trailing
// newline). Round-trips through parse_stroke_line.
std::string to_json_line(const v1::StrokeEvent& event);

// "PATH:LINE: message".
std::string at_line(std::string_view path, int line, std::string_view message);

}  // namespace sculpt::wire
