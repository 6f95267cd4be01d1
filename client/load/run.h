#pragma once
// A whole `sculpt-load` run: sessions, clients, the sending phases (one, or the ramp's
// steps), the drain and the replica check at the end, the report.

#include <ostream>

#include "load/options.h"
#include "load/report.h"

namespace sculpt::load {

// Runs the load described by `options` and fills `report`. The progress line goes to
// `progress` (stderr; \r-updated when `progress_tty`), error messages to `err`. Returns the
// exit status (kExitOk, kExitFailed, kExitUsage, kExitUnreachable), also in report.exit_code.
int run_load(const Options& options, Report& report, std::ostream& progress, bool progress_tty,
             std::ostream& err);

// Ends the sending early, as if the duration had passed (async-signal-safe: SIGINT's
// handler calls it); the run still drains, checks the replicas and reports, and fails with
// "interrupted".
void interrupt_load();

}  // namespace sculpt::load
