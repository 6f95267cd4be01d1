#pragma once
// The report of a `sculpt-load` run: what was measured, as a human table (stdout) and as
// JSON (--json FILE). Field meanings: docs/load.md, "The report".

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "load/latency.h"
#include "load/load_client.h"
#include "load/options.h"

namespace sculpt::load {

// Counters over a measured window and the rates they give.
struct WindowFigures {
  double seconds = 0.0;     // wall time of the window
  ClientCounters counters;  // differences over the window, summed over clients
  double dabs_per_s = 0, deltas_per_s = 0, bytes_in_per_s = 0, bytes_out_per_s = 0;
  std::optional<double> server_cpu_cores;  // with --server-pid
  double load_cpu_cores = 0.0;             // this process
};

// One step of the ramp (or the single phase of a plain run).
struct StepReport {
  int index = 0;
  double rate_per_client = 0.0;
  WindowFigures window;
  LatencySummary latency;
  std::uint64_t errors = 0;
  std::uint64_t unconfirmed = 0;  // dabs neither named by a delta nor refused after the drain
  bool sustained = false;
  std::string why;  // why it is not sustained
};

struct SessionReport {
  std::string id;
  std::uint64_t seq = 0;
  std::uint64_t faces = 0;
  int clients = 0;
  int replicas_checked = 0;
  int mismatches = 0;
};

struct Report {
  Options options;
  std::string started_at;  // UTC, ISO 8601
  std::array<double, 3> loadavg_start{0, 0, 0}, loadavg_end{0, 0, 0};
  int clients_connected = 0;

  ClientCounters totals;   // over the whole run, summed over clients
  WindowFigures measured;  // over the sending phases
  LatencySummary latency;  // every confirmed dab of the sending phases
  std::uint64_t errors = 0;
  std::map<std::string, std::uint64_t> errors_by_kind;
  std::vector<std::string> error_samples;
  int replicas_checked = 0;
  int mismatches = 0;
  std::vector<SessionReport> sessions;

  std::vector<StepReport> steps;  // the ramp's steps (one for a plain run)
  std::optional<int> best_step;   // the ramp's highest sustained step

  int exit_code = 0;
  std::vector<std::string> failures;  // why the exit code is not 0
};

// The closing table (stdout).
std::string format_table(const Report& report);
// The JSON document of --json.
std::string format_json(const Report& report);

}  // namespace sculpt::load
