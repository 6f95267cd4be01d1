#include "cli/stroke_file.h"

#include <google/protobuf/util/json_util.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

namespace sculpt::cli {

namespace {

std::string trim(const std::string& s) {
  const char* ws = " \t\r\n\f\v";
  const std::size_t b = s.find_first_not_of(ws);
  if (b == std::string::npos) return {};
  const std::size_t e = s.find_last_not_of(ws);
  return s.substr(b, e - b + 1);
}

std::string first_line(const std::string& s) { return s.substr(0, s.find('\n')); }

}  // namespace

bool read_stroke_file(const std::string& path, std::vector<StrokeLine>& out, std::string* error) {
  out.clear();
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    *error = path + ": cannot open: " + std::strerror(errno);
    return false;
  }
  std::ostringstream buffer;
  buffer << in.rdbuf();
  std::string text = buffer.str();
  if (text.rfind("\xEF\xBB\xBF", 0) == 0) text.erase(0, 3);  // a UTF-8 byte order mark
  std::istringstream lines(text);
  std::string raw;
  std::size_t number = 0;
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;  // a misspelt field must not pass silently
  while (std::getline(lines, raw)) {
    ++number;
    const std::string line = trim(raw);
    if (line.empty() || line[0] == '#') continue;
    StrokeLine s;
    s.line = number;
    const auto st = google::protobuf::util::JsonStringToMessage(line, &s.event, options);
    if (!st.ok()) {
      const auto m = st.message();
      *error = path + ":" + std::to_string(number) + ": cannot parse stroke event: " +
               first_line(std::string(m.data(), m.size()));
      return false;
    }
    if (s.event.event_case() == sculpt::v1::StrokeEvent::EVENT_NOT_SET) {
      *error = path + ":" + std::to_string(number) +
               ": stroke event has none of begin, dab, end, undo, redo";
      return false;
    }
    out.push_back(std::move(s));
  }
  if (in.bad()) {
    *error = path + ": read error";
    return false;
  }
  return true;
}

}  // namespace sculpt::cli
