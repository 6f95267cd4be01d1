#include "telemetry/log.h"

#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <charconv>
#include <ctime>
#include <mutex>
#include <system_error>
#include <utility>

namespace sculpt::telemetry {
namespace {

std::atomic<Level> g_min_level{Level::kInfo};

std::mutex& sink_mutex() {
  static std::mutex mutex;
  return mutex;
}

// guarded by sink_mutex(); empty means stderr
LogSink& sink() {
  static LogSink s;
  return s;
}

template <typename T>
std::string number_to_string(T v) {
  char buf[64];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), v);
  if (ec != std::errc()) return "?";
  return std::string(buf, end);
}

bool needs_quotes(std::string_view v) {
  if (v.empty()) return true;
  for (const char c : v) {
    const auto u = static_cast<unsigned char>(c);
    if (u <= 0x20 || u == 0x7f || c == '=' || c == '"') return true;
  }
  return false;
}

void append_value(std::string& out, std::string_view v) {
  if (!needs_quotes(v)) {
    out += v;
    return;
  }
  out += '"';
  for (const char c : v) {
    const auto u = static_cast<unsigned char>(c);
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\r':
        out += "\\r";
        break;
      case '\t':
        out += "\\t";
        break;
      default:
        if (u < 0x20 || u == 0x7f) {
          static constexpr char kHex[] = "0123456789abcdef";
          out += "\\u00";
          out += kHex[u >> 4];
          out += kHex[u & 0xf];
        } else {
          out += c;
        }
    }
  }
  out += '"';
}

void append_timestamp(std::string& out, std::chrono::system_clock::time_point ts) {
  using namespace std::chrono;
  const auto ms_since_epoch = duration_cast<milliseconds>(ts.time_since_epoch()).count();
  // note: floor division, so instants before 1970 still get a millisecond in [0, 999]
  auto secs = ms_since_epoch / 1000;
  auto ms = ms_since_epoch % 1000;
  if (ms < 0) {
    ms += 1000;
    secs -= 1;
  }
  const std::time_t t = static_cast<std::time_t>(secs);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[48];
  const std::size_t n = std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%S", &tm);
  out.append(buf, n);
  char frac[8];
  frac[0] = '.';
  frac[1] = static_cast<char>('0' + ms / 100);
  frac[2] = static_cast<char>('0' + ms / 10 % 10);
  frac[3] = static_cast<char>('0' + ms % 10);
  frac[4] = 'Z';
  out.append(frac, 5);
}

void write_stderr(std::string_view line) {
  const char* p = line.data();
  std::size_t left = line.size();
  while (left > 0) {
    const ssize_t n = ::write(STDERR_FILENO, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      return;  // note: nowhere left to report a failing stderr
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
}

}  // namespace

Field::Field(std::string_view k, std::string_view v) : key(k), value(v) {}
Field::Field(std::string_view k, const char* v) : key(k), value(v ? v : "") {}
Field::Field(std::string_view k, const std::string& v) : key(k), value(v) {}
Field::Field(std::string_view k, int v) : key(k), value(number_to_string(v)) {}
Field::Field(std::string_view k, unsigned v) : key(k), value(number_to_string(v)) {}
Field::Field(std::string_view k, long v) : key(k), value(number_to_string(v)) {}
Field::Field(std::string_view k, unsigned long v) : key(k), value(number_to_string(v)) {}
Field::Field(std::string_view k, long long v) : key(k), value(number_to_string(v)) {}
Field::Field(std::string_view k, unsigned long long v) : key(k), value(number_to_string(v)) {}
Field::Field(std::string_view k, double v) : key(k), value(number_to_string(v)) {}
Field::Field(std::string_view k, bool v) : key(k), value(v ? "true" : "false") {}

std::string_view level_name(Level level) {
  switch (level) {
    case Level::kDebug:
      return "debug";
    case Level::kInfo:
      return "info";
    case Level::kWarn:
      return "warn";
    case Level::kError:
      return "error";
  }
  return "unknown";
}

std::optional<Level> parse_level(std::string_view name) {
  std::string lower(name);
  for (char& c : lower) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  if (lower == "debug") return Level::kDebug;
  if (lower == "info") return Level::kInfo;
  if (lower == "warn" || lower == "warning") return Level::kWarn;
  if (lower == "error") return Level::kError;
  return std::nullopt;
}

void set_min_level(Level level) { g_min_level.store(level, std::memory_order_relaxed); }

Level min_level() { return g_min_level.load(std::memory_order_relaxed); }

bool is_enabled(Level level) { return static_cast<int>(level) >= static_cast<int>(min_level()); }

std::string format_line(std::chrono::system_clock::time_point ts, Level level, std::string_view msg,
                        std::initializer_list<Field> fields) {
  std::string line;
  line.reserve(64 + msg.size() + fields.size() * 24);
  line += "ts=";
  append_timestamp(line, ts);
  line += " level=";
  line += level_name(level);
  line += " msg=";
  append_value(line, msg);
  for (const Field& f : fields) {
    line += ' ';
    line += f.key;
    line += '=';
    append_value(line, f.value);
  }
  line += '\n';
  return line;
}

void log(Level level, std::string_view msg, std::initializer_list<Field> fields) {
  if (!is_enabled(level)) return;
  // format outside the lock; only the write is serialized
  const std::string line = format_line(std::chrono::system_clock::now(), level, msg, fields);
  std::lock_guard lock(sink_mutex());
  if (const LogSink& s = sink()) {
    s(line);
  } else {
    write_stderr(line);
  }
}

void set_log_sink(LogSink s) {
  std::lock_guard lock(sink_mutex());
  sink() = std::move(s);
}

}  // namespace sculpt::telemetry
