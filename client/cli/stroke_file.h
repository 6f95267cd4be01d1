#pragma once
// Reading a stroke file (docs/stroke-files.md) on the client: JSON Lines of
// sculpt.v1.StrokeEvent parsed with protobuf's JSON parser, without the engine or the
// replay library. Values are not validated here (the server validates and answers with an
// EventError); only the syntax and "exactly one event per line" are checked.

#include <cstddef>
#include <string>
#include <vector>

#include "sculpt/v1/sculpt.pb.h"

namespace sculpt::cli {

struct StrokeLine {
  std::size_t line = 0;  // 1-based line number in the file
  sculpt::v1::StrokeEvent event;
};

// Parses every non-blank line whose first non-blank character is not '#'. False with
// "FILE:LINE: message" (or "FILE: message" when it cannot be read) in *error.
bool read_stroke_file(const std::string& path, std::vector<StrokeLine>& out, std::string* error);

}  // namespace sculpt::cli
