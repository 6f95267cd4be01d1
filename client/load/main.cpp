// sculpt-load: the load generator for stroke streams (docs/load.md).
//
//   sculpt-load --server 127.0.0.1:50051 --clients 8 --sessions 2 --rate 60
//       --duration 20 --seed 7 --json report.json --max-p99-ms 50
//
// N clients over M sessions stream seeded, plausible strokes at R dabs per second each; the
// latency of every dab (sent -> the Delta that names it) goes into the report, every
// client's replica is checked against the session's checksum at the end. Progress on
// stderr, the table on stdout, the JSON report in --json FILE.

#include <signal.h>
#include <unistd.h>

#include <fstream>
#include <iostream>

#include "load/options.h"
#include "load/report.h"
#include "load/run.h"

namespace {

// The first SIGINT or SIGTERM ends the sending and still reports; a second one kills.
void on_signal(int) { sculpt::load::interrupt_load(); }

}  // namespace

int main(int argc, char** argv) {
  using namespace sculpt::load;
  bool help = false;
  std::string error;
  const std::optional<Options> options = parse_options(argc, argv, &help, &error);
  if (help) {
    std::cout << usage();
    return kExitOk;
  }
  if (!options) {
    std::cerr << "sculpt-load: " << error << "\n(sculpt-load --help for the flags)\n";
    return kExitUsage;
  }
  struct sigaction action {};
  action.sa_handler = on_signal;
  action.sa_flags = SA_RESETHAND;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  Report report;
  int code = run_load(*options, report, std::cerr, isatty(STDERR_FILENO) != 0, std::cerr);
  std::cout << format_table(report) << std::flush;
  if (!options->json_path.empty()) {
    std::ofstream out(options->json_path, std::ios::binary | std::ios::trunc);
    out << format_json(report);
    out.close();
    if (!out) {
      std::cerr << "sculpt-load: cannot write " << options->json_path << "\n";
      if (code == kExitOk) code = kExitFailed;
    }
  }
  return code;
}
