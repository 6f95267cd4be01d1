#pragma once
// Structured log lines for sculpt-server: one logfmt line per event on stderr.
//
//   log(Level::kInfo, "listening", {{"grpc", grpc_addr}, {"http", http_addr}});
//
// writes
//
//   ts=2026-12-13T21:30:00.123Z level=info msg=listening grpc=127.0.0.1:50051 http=127.0.0.1:8080
//
// Line format: `ts` (UTC, ISO 8601, milliseconds), `level` (debug, info, warn, error), `msg`,
// then the fields in the order given, each `key=value`, separated by one space, ended by
// '\n'. Keys are written as given (use [a-z0-9_.]; they are not escaped). A value is quoted
// when it is empty or contains a space, '=', '"' or a control character (bytes < 0x20 and
// 0x7f); inside quotes '"' and '\' are backslash-escaped, '\n' '\r' '\t' become \n \r \t and
// other control bytes \u00XX. Other bytes (UTF-8 included) pass through unchanged. Numbers
// print in full: integers exactly, doubles in the shortest form that round-trips.
//
// Thread-safety: every function here may be called from any thread. A line is formatted
// first and then written with one write(2) under a process-wide mutex, so lines from
// concurrent threads never interleave. A line below the minimum level (default kInfo) costs
// one relaxed atomic load, but its fields are still built by the caller: guard expensive
// fields with `if (is_enabled(Level::kDebug))`.

#include <chrono>
#include <cstdint>
#include <functional>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>

namespace sculpt::telemetry {

enum class Level { kDebug, kInfo, kWarn, kError };

// One `key=value` of a line. The value is formatted at construction; `key` must outlive
// the log() call (a string literal, normally).
struct Field {
  std::string_view key;
  std::string value;

  Field(std::string_view k, std::string_view v);
  Field(std::string_view k, const char* v);  // note: without it a literal would pick bool
  Field(std::string_view k, const std::string& v);
  Field(std::string_view k, int v);
  Field(std::string_view k, unsigned v);
  Field(std::string_view k, long v);           // std::int64_t on Linux
  Field(std::string_view k, unsigned long v);  // std::uint64_t, std::size_t on Linux
  Field(std::string_view k, long long v);
  Field(std::string_view k, unsigned long long v);
  Field(std::string_view k, double v);
  Field(std::string_view k, bool v);  // true / false
};

// Writes one line if `level` is at or above the minimum level.
void log(Level level, std::string_view msg, std::initializer_list<Field> fields = {});

// The minimum level written; lines below it are dropped. Default kInfo.
void set_min_level(Level level);
Level min_level();
bool is_enabled(Level level);

// "debug", "info", "warn", "error".
std::string_view level_name(Level level);
// The inverse of level_name(), ASCII case-insensitive; "warning" is accepted for kWarn.
// Returns nullopt for anything else.
std::optional<Level> parse_level(std::string_view name);

// The line log() would write at time `ts`, with its trailing '\n'. Pure; for tests and for
// callers that route lines elsewhere.
std::string format_line(std::chrono::system_clock::time_point ts, Level level, std::string_view msg,
                        std::initializer_list<Field> fields = {});

// Test hook: where finished lines go. The sink receives each whole line (with its '\n'),
// called under the log mutex, so calls are serialized; it must not call log(). An empty
// sink restores the default, write(2) to stderr (fd 2).
using LogSink = std::function<void(std::string_view line)>;
void set_log_sink(LogSink sink);

}  // namespace sculpt::telemetry
