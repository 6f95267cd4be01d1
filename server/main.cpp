// sculpt-server: the sculpting service, and its offline runner.
//
//   sculpt-server replay --base SPEC [--base SPEC ...] --strokes FILE [--out FILE] [--stats]
//   sculpt-server --help
//
// Exit codes: 0 success, 1 the result could not be written, 2 bad usage or bad input.

#include <google/protobuf/stubs/common.h>

#include <iostream>
#include <string>
#include <string_view>
#include <vector>

#include "replay/replay.h"

namespace {

constexpr std::string_view kUsage =
    "usage:\n"
    "  sculpt-server replay --base SPEC [--base SPEC ...] --strokes FILE [--out FILE] [--stats]\n"
    "  sculpt-server serve      (not built yet)\n"
    "  sculpt-server --help\n"
    "\n"
    "replay applies a stroke file (JSON Lines of sculpt.v1.StrokeEvent, see\n"
    "docs/stroke-files.md) to a base mesh and prints a JSON report on stdout.\n"
    "  --base SPEC     icosphere:N[@x,y,z] (N in 0..9), cube[@x,y,z], plane[@x,y,z],\n"
    "                  torus[@x,y,z], or an .obj/.ply/.off file; repeat to add disjoint\n"
    "                  components\n"
    "  --strokes FILE  the stroke file\n"
    "  --out FILE      write the result mesh (.obj, .ply or .off)\n"
    "  --stats         add per-operator times, operator counts and stroked-region quality\n"
    "\n"
    "exit status: 0 ok, 1 the result could not be written, 2 bad usage or bad input\n";

int usage_error(const std::string& why) {
  std::cerr << "sculpt-server: " << why << "\n\n" << kUsage;
  return 2;
}

// Parses the flags after "replay". Accepts "--flag VALUE" and "--flag=VALUE".
int replay_main(const std::vector<std::string_view>& args) {
  sculpt::replay::ReplayOptions options;
  bool have_strokes = false;
  for (std::size_t i = 0; i < args.size(); ++i) {
    std::string_view flag = args[i];
    std::string_view inline_value;
    bool has_inline = false;
    if (flag.starts_with("--")) {
      if (const std::size_t eq = flag.find('='); eq != std::string_view::npos) {
        inline_value = flag.substr(eq + 1);
        flag = flag.substr(0, eq);
        has_inline = true;
      }
    }
    const auto take_value = [&](std::string& out) -> bool {
      if (has_inline) {
        out = std::string(inline_value);
        return true;
      }
      if (i + 1 >= args.size()) return false;
      out = std::string(args[++i]);
      return true;
    };
    if (flag == "--help" || flag == "-h") {
      std::cout << kUsage;
      return 0;
    } else if (flag == "--base") {
      std::string spec;
      if (!take_value(spec)) return usage_error("--base needs a SPEC");
      options.bases.push_back(std::move(spec));
    } else if (flag == "--strokes") {
      if (have_strokes) return usage_error("--strokes given twice");
      if (!take_value(options.strokes_path)) return usage_error("--strokes needs a FILE");
      have_strokes = true;
    } else if (flag == "--out") {
      if (!take_value(options.out_path)) return usage_error("--out needs a FILE");
    } else if (flag == "--stats") {
      if (has_inline) return usage_error("--stats takes no value");
      options.stats = true;
    } else {
      return usage_error("unknown replay option '" + std::string(args[i]) + "'");
    }
  }
  if (options.bases.empty()) return usage_error("replay needs at least one --base SPEC");
  if (!have_strokes || options.strokes_path.empty()) {
    return usage_error("replay needs --strokes FILE");
  }
  return sculpt::replay::run_replay(options, std::cout, std::cerr);
}

}  // namespace

int main(int argc, char** argv) {
  GOOGLE_PROTOBUF_VERIFY_VERSION;
  const std::vector<std::string_view> args(argv + 1, argv + argc);
  int rc = 2;
  if (args.empty() || args[0] == "serve") {
    std::cerr << "sculpt-server: the network server is not built yet; use 'sculpt-server "
                 "replay' (see --help)\n";
    rc = 2;
  } else if (args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
    std::cout << kUsage;
    rc = 0;
  } else if (args[0] == "replay") {
    rc = replay_main({args.begin() + 1, args.end()});
  } else {
    rc = usage_error("unknown command '" + std::string(args[0]) + "'");
  }
  google::protobuf::ShutdownProtobufLibrary();
  return rc;
}
