#include "wire/stroke_file.h"

#include <google/protobuf/util/json_util.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

namespace sculpt::wire {
namespace {

// Protobuf's parse messages may go on with a copy of the input and a caret under the
// error; keep the first line, the diagnosis.
std::string first_line(std::string s) {
  if (const std::size_t eol = s.find_first_of("\r\n"); eol != std::string::npos) s.resize(eol);
  while (!s.empty() && (s.back() == ' ' || s.back() == '.')) s.pop_back();
  return s;
}

std::string_view trim(std::string_view s) {
  const auto is_space = [](char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v';
  };
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

}  // namespace

bool parse_stroke_line(std::string_view line, v1::StrokeEvent& out, std::string* error) {
  out.Clear();
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;  // a misspelt field must not pass silently
  const auto st = google::protobuf::util::JsonStringToMessage(
      google::protobuf::StringPiece(line.data(), line.size()), &out, options);
  if (!st.ok()) {
    const auto m = st.message();
    if (error) *error = "cannot parse stroke event: " + first_line(std::string(m.data(), m.size()));
    return false;
  }
  if (out.event_case() == v1::StrokeEvent::EVENT_NOT_SET) {
    if (error) *error = "stroke event has none of begin, dab, end, undo, redo";
    return false;
  }
  return true;
}

StrokeFileStatus parse_stroke_text(std::string_view text, std::string_view name, StrokeFile& out,
                                   const EventCheck& check) {
  out.path = std::string(name);
  out.events.clear();
  // a UTF-8 byte order mark is not part of the first line
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  int line_number = 0;
  std::size_t pos = 0;
  std::string error;
  while (pos <= text.size()) {
    const std::size_t eol = std::min(text.find('\n', pos), text.size());
    const std::string_view line = trim(text.substr(pos, eol - pos));
    ++line_number;
    pos = eol + 1;
    if (line.empty() || line.front() == '#') continue;
    StrokeFileEvent ev;
    ev.line = line_number;
    if (!parse_stroke_line(line, ev.event, &error) || (check && !check(ev.event, &error)))
      return {StrokeFileStatus::Code::kBadLine, at_line(name, line_number, error)};
    out.events.push_back(std::move(ev));
  }
  return {};
}

StrokeFileStatus read_stroke_file(const std::string& path, StrokeFile& out,
                                  const EventCheck& check) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    return {StrokeFileStatus::Code::kCannotRead,
            path + ": cannot open stroke file: " + std::strerror(errno)};
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return {StrokeFileStatus::Code::kCannotRead, path + ": cannot read stroke file"};
  return parse_stroke_text(text.str(), path, out, check);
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

std::string at_line(std::string_view path, int line, std::string_view message) {
  return std::string(path) + ":" + std::to_string(line) + ": " + std::string(message);
}

}  // namespace sculpt::wire
