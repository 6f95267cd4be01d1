#pragma once
// The command line of `sculpt-load` (docs/load.md): what to run against which server, how
// the strokes look, the bounds that decide the exit status.

#include <sys/types.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "sculpt/v1/sculpt.pb.h"

namespace sculpt::load {

// Exit statuses (docs/load.md, "Exit status").
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailed = 1;       // a bound broken, an error, a replica mismatch
inline constexpr int kExitUsage = 2;        // bad flags, an unknown --session, a bad --base
inline constexpr int kExitUnreachable = 3;  // the server did not answer

// How a dab names its place.
enum class DabKind {
  kRay,    // a pick ray from outside toward the centre: hits the sculpted surface (default)
  kPoint,  // a point on the unit sphere with its outward normal
};

// Which clients keep a replica of their session and have its checksum compared at the end.
enum class ReplicaMode {
  kAll,    // every client (default)
  kFirst,  // the first client of each session (the replica's decoding costs client CPU)
  kNone,   // none: latency only, mismatches are not checked
};

// An inclusive range of a stroke parameter, drawn uniformly per stroke.
struct Range {
  double min = 0.0;
  double max = 0.0;
};

// The stroke generator's parameters (strokes.h).
struct StrokeOptions {
  // Tools drawn per stroke, equally likely after the weights below (docs/load.md).
  std::vector<sculpt::v1::BrushTool> tools = {
      sculpt::v1::BRUSH_TOOL_DRAW,    sculpt::v1::BRUSH_TOOL_CLAY,   sculpt::v1::BRUSH_TOOL_CREASE,
      sculpt::v1::BRUSH_TOOL_INFLATE, sculpt::v1::BRUSH_TOOL_SMOOTH, sculpt::v1::BRUSH_TOOL_FLATTEN,
      sculpt::v1::BRUSH_TOOL_PINCH};
  Range radius{0.05, 0.2};              // world units on the unit sphere, log-uniform
  Range dabs_per_stroke{20, 150};       // integers
  Range pause_ms{100, 300};             // between the end of a stroke and the next begin
  Range detail_per_radius{0.15, 0.3};   // constant detail size = radius * this
  Range spacing_per_radius{0.15, 0.3};  // path length between two dabs = radius * this
  DabKind dab_kind = DabKind::kRay;
};

struct Options {
  std::string server = "127.0.0.1:50051";
  bool tls = false;     // --tls
  std::string ca_file;  // --ca FILE
  int clients = 1;
  int sessions = 1;                      // sessions to create (ignored with --session)
  std::vector<std::string> session_ids;  // --session: join these instead of creating
  std::vector<std::string> keys;         // --key: the editor key of each --session, in order
  std::string operator_token;            // --admin-token-file: sent with every call
  std::string base = "icosphere:4";      // primitive of created sessions
  double rate = 60.0;                    // dabs per second per client while stroking
  std::optional<double> duration_s;      // default 10 unless --dabs is given
  std::optional<std::uint64_t> dabs;     // per client
  std::uint64_t seed = 1;
  std::string json_path;  // empty: no JSON report
  std::optional<double> max_p99_ms;
  bool ramp = false;
  std::optional<double> ramp_p99_ms;  // default: --max-p99-ms, else 50
  double ramp_factor = 1.25;
  double step_s = 5.0;
  double ramp_max_rate = 5000.0;  // per client
  int ramp_max_steps = 30;
  std::optional<pid_t> server_pid;
  ReplicaMode replica = ReplicaMode::kAll;
  double connect_timeout_s = 5.0;
  double drain_timeout_s = 30.0;
  bool progress = true;
  StrokeOptions strokes;

  // The effective run length of a plain run: --duration, else unbounded with --dabs, else 10.
  std::optional<double> effective_duration_s() const;
  double effective_ramp_p99_ms() const;
};

// The usage text (`sculpt-load --help`).
std::string usage();

// Parses argv[1..]. Returns nullopt with a message in *error on a bad flag or value; sets
// *help when --help was given (the options are then the defaults).
std::optional<Options> parse_options(int argc, char** argv, bool* help, std::string* error);

// "draw", "clay", ... as the flags spell them.
const char* tool_name(sculpt::v1::BrushTool tool);
const char* dab_kind_name(DabKind kind);
const char* replica_mode_name(ReplicaMode mode);

}  // namespace sculpt::load
