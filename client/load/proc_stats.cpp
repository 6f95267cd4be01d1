#include "load/proc_stats.h"

#include <sys/resource.h>
#include <unistd.h>

#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

namespace sculpt::load {

std::optional<double> process_cpu_seconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  if (!in) return std::nullopt;
  const std::string line((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // note: the command name (field 2) is in parentheses and may hold spaces: parse after the
  // last ')'; field 3 (state) comes first there, utime and stime are fields 14 and 15
  const std::size_t close = line.rfind(')');
  if (close == std::string::npos) return std::nullopt;
  std::istringstream fields(line.substr(close + 1));
  std::vector<std::string> f;
  for (std::string s; fields >> s;) f.push_back(s);
  if (f.size() < 13) return std::nullopt;
  const long ticks = sysconf(_SC_CLK_TCK);
  if (ticks <= 0) return std::nullopt;
  try {
    const double utime = std::stod(f[11]), stime = std::stod(f[12]);
    return (utime + stime) / static_cast<double>(ticks);
  } catch (...) {
    return std::nullopt;
  }
}

double self_cpu_seconds() {
  rusage u{};
  if (getrusage(RUSAGE_SELF, &u) != 0) return 0.0;
  const auto sec = [](const timeval& t) {
    return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_usec) * 1e-6;
  };
  return sec(u.ru_utime) + sec(u.ru_stime);
}

std::array<double, 3> load_average() {
  std::array<double, 3> a{0, 0, 0};
  std::ifstream in("/proc/loadavg");
  if (in) in >> a[0] >> a[1] >> a[2];
  if (!in) a = {0, 0, 0};
  return a;
}

}  // namespace sculpt::load
