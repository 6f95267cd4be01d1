#pragma once
// CPU time of a process and the machine's load average, from /proc (Linux), for the report's
// "server CPU" (cores busy on average over a window) and the shared-machine context.

#include <sys/types.h>

#include <array>
#include <optional>

namespace sculpt::load {

// utime + stime of process `pid` in seconds (/proc/PID/stat); nullopt when unreadable.
std::optional<double> process_cpu_seconds(pid_t pid);
// user + system CPU seconds of this process (getrusage).
double self_cpu_seconds();
// The 1, 5 and 15 minute load averages (/proc/loadavg); zeros when unreadable.
std::array<double, 3> load_average();

}  // namespace sculpt::load
