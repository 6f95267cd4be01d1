#include "load/options.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <iostream>
#include <map>
#include <sstream>

#include "lib/session_client.h"
#include "wire/token_file.h"

namespace sculpt::load {

namespace v1 = sculpt::v1;

namespace {

struct ToolName {
  const char* name;
  v1::BrushTool tool;
};
constexpr ToolName kTools[] = {
    {"draw", v1::BRUSH_TOOL_DRAW},
    {"clay", v1::BRUSH_TOOL_CLAY},
    {"crease", v1::BRUSH_TOOL_CREASE},
    {"smooth", v1::BRUSH_TOOL_SMOOTH},
    {"inflate", v1::BRUSH_TOOL_INFLATE},
    {"flatten", v1::BRUSH_TOOL_FLATTEN},
    {"pinch", v1::BRUSH_TOOL_PINCH},
    {"grab", v1::BRUSH_TOOL_GRAB},
    {"snake_hook", v1::BRUSH_TOOL_SNAKE_HOOK},
};

bool parse_double(const std::string& s, double* out) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (errno != 0 || end != s.c_str() + s.size() || !std::isfinite(v)) return false;
  *out = v;
  return true;
}

bool parse_u64(const std::string& s, std::uint64_t* out) {
  if (s.empty() || s[0] == '-' || s[0] == '+') return false;
  errno = 0;
  char* end = nullptr;
  const unsigned long long v = std::strtoull(s.c_str(), &end, 10);
  if (errno != 0 || end != s.c_str() + s.size()) return false;
  *out = static_cast<std::uint64_t>(v);
  return true;
}

// "A-B" or "A" (then min = max = A); both >= 0 and min <= max.
bool parse_range(const std::string& s, Range* out) {
  const std::size_t dash = s.find('-', 1);
  Range r;
  if (dash == std::string::npos) {
    if (!parse_double(s, &r.min)) return false;
    r.max = r.min;
  } else if (!parse_double(s.substr(0, dash), &r.min) ||
             !parse_double(s.substr(dash + 1), &r.max)) {
    return false;
  }
  if (r.min < 0.0 || r.max < r.min) return false;
  *out = r;
  return true;
}

bool parse_tools(const std::string& s, std::vector<v1::BrushTool>* out) {
  std::vector<v1::BrushTool> tools;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    bool found = false;
    for (const ToolName& t : kTools) {
      if (item == t.name) {
        tools.push_back(t.tool);
        found = true;
      }
    }
    if (!found) return false;
  }
  if (tools.empty()) return false;
  *out = std::move(tools);
  return true;
}

}  // namespace

std::optional<double> Options::effective_duration_s() const {
  if (duration_s) return duration_s;
  if (dabs) return std::nullopt;
  return 10.0;
}

double Options::effective_ramp_p99_ms() const {
  if (ramp_p99_ms) return *ramp_p99_ms;
  if (max_p99_ms) return *max_p99_ms;
  return 50.0;
}

const char* tool_name(v1::BrushTool tool) {
  for (const ToolName& t : kTools)
    if (t.tool == tool) return t.name;
  return "unknown";
}

const char* dab_kind_name(DabKind kind) { return kind == DabKind::kRay ? "ray" : "point"; }

const char* replica_mode_name(ReplicaMode mode) {
  switch (mode) {
    case ReplicaMode::kAll:
      return "all";
    case ReplicaMode::kFirst:
      return "first";
    case ReplicaMode::kNone:
      return "none";
  }
  return "all";
}

std::string usage() {
  return R"(usage: sculpt-load [flags]

Streams plausible brush strokes from N clients over M sessions of a running sculpt-server,
measures each dab's latency (sent -> the Delta that names it), checks every client's replica
against the session's checksum at the end, and reports (docs/load.md).

connection and sessions
  --server HOST:PORT       gRPC address of the server (default 127.0.0.1:50051)
  --tls                    speak TLS (a server started with --tls-cert)
  --ca FILE                PEM certificate(s) to verify the server with (default: the
                           system's roots)
  --clients N              simulated sculptors, each with its own connection (default 1)
  --sessions M             sessions to create, clients spread round-robin (default 1)
  --base SPEC              primitive of the created sessions (default icosphere:4)
  --session ID             join this existing session instead (repeatable; replaces
                           --sessions and --base)
  --key KEY                the editor key of each --session, in the same order (created
                           sessions use the keys their creation returned)
  --admin-token-file FILE  the operator token (the file's first line): opens any session,
                           and lifts the server's limit on sessions created per hour
  --connect-timeout S      seconds to wait for the server to answer (default 5)

load
  --rate R                 dabs per second per client while a stroke is drawn (default 60)
  --duration SECONDS       how long to send (default 10, or unbounded with --dabs)
  --dabs N                 dabs per client, then stop (with --duration: whichever first)
  --seed S                 seed of every stroke; the same seed sends the same events (1)
  --tools LIST             comma-separated: draw,clay,crease,inflate,smooth,flatten,pinch
                           (default: these seven), also grab,snake_hook
  --radius A-B             brush radius, world units on the unit sphere (0.05-0.2)
  --stroke-dabs A-B        dabs per stroke (20-150)
  --pause-ms A-B           pause between strokes, ms (100-300; 0 for none)
  --detail A-B             constant detail size as a fraction of the radius (0.15-0.3;
                           larger is coarser: fewer new faces per dab)
  --dab-kind ray|point     ray: picks from radius 3 toward the centre, hitting the
                           sculpted surface (default); point: unit-sphere points
  --replica all|first|none clients that keep and check a replica (default all;
                           --mirror is its deprecated old name)

ramp
  --ramp                   raise the rate step by step while p99 holds; report the highest
                           sustained rate
  --ramp-p99-ms X          the ramp's bound on p99 latency (default --max-p99-ms, else 50)
  --ramp-factor F          rate factor from one step to the next (default 1.25)
  --step-seconds S         length of one step (default 5)
  --ramp-max-rate R        stop raising at this rate per client (default 5000)
  --ramp-max-steps N       at most this many steps (default 30)

report
  --json FILE              write the machine-readable report to FILE
  --max-p99-ms X           fail (exit 1) when p99 latency exceeds X ms
  --server-pid PID         report the server's CPU use (/proc/PID/stat; same machine)
  --drain-timeout S        seconds to wait at the end for acks, deltas, replicas (30)
  --quiet                  no progress line
  --help                   this text

Exit status: 0 ok; 1 a bound broken, an error or a replica mismatch; 2 bad usage (also an
unknown --session or a refused --base); 3 server unreachable.
)";
}

std::optional<Options> parse_options(int argc, char** argv, bool* help, std::string* error) {
  Options o;
  *help = false;
  using Setter = std::function<bool(const std::string&)>;
  const auto positive_int = [](int* target) {
    return [target](const std::string& v) {
      std::uint64_t n = 0;
      if (!parse_u64(v, &n) || n == 0 || n > 100000) return false;
      *target = static_cast<int>(n);
      return true;
    };
  };
  const auto positive_double = [](double* target) {
    return [target](const std::string& v) { return parse_double(v, target) && *target > 0.0; };
  };
  const auto positive_optional = [](std::optional<double>* target) {
    return [target](const std::string& v) {
      double d = 0.0;
      if (!parse_double(v, &d) || d <= 0.0) return false;
      *target = d;
      return true;
    };
  };
  const Setter replica_mode = [&](const std::string& v) {
    if (v == "all")
      o.replica = ReplicaMode::kAll;
    else if (v == "first")
      o.replica = ReplicaMode::kFirst;
    else if (v == "none")
      o.replica = ReplicaMode::kNone;
    else
      return false;
    return true;
  };
  const std::map<std::string, Setter> with_value = {
      {"--server",
       [&](const std::string& v) {
         o.server = v;
         return !v.empty();
       }},
      {"--ca",
       [&](const std::string& v) {
         o.ca_file = v;
         return !v.empty();
       }},
      {"--clients", positive_int(&o.clients)},
      {"--sessions", positive_int(&o.sessions)},
      {"--base",
       [&](const std::string& v) {
         o.base = v;
         return !v.empty();
       }},
      {"--session",
       [&](const std::string& v) {
         o.session_ids.push_back(v);
         return !v.empty();
       }},
      {"--key",
       [&](const std::string& v) {
         o.keys.push_back(v);
         return !v.empty();
       }},
      {"--admin-token-file",
       [&](const std::string& v) {
         std::string why;  // note: the caller says "bad value for --admin-token-file"
         return wire::read_token_file(v, &o.operator_token, &why);
       }},
      {"--connect-timeout", positive_double(&o.connect_timeout_s)},
      {"--rate", positive_double(&o.rate)},
      {"--duration", positive_optional(&o.duration_s)},
      {"--dabs",
       [&](const std::string& v) {
         std::uint64_t n = 0;
         if (!parse_u64(v, &n) || n == 0) return false;
         o.dabs = n;
         return true;
       }},
      {"--seed", [&](const std::string& v) { return parse_u64(v, &o.seed); }},
      {"--tools", [&](const std::string& v) { return parse_tools(v, &o.strokes.tools); }},
      {"--radius",
       [&](const std::string& v) {
         return parse_range(v, &o.strokes.radius) && o.strokes.radius.min > 0.0;
       }},
      {"--stroke-dabs",
       [&](const std::string& v) {
         Range& r = o.strokes.dabs_per_stroke;
         return parse_range(v, &r) && r.min >= 1.0 && r.max <= 1e6 && r.min == std::floor(r.min) &&
                r.max == std::floor(r.max);
       }},
      {"--detail",
       [&](const std::string& v) {
         return parse_range(v, &o.strokes.detail_per_radius) &&
                o.strokes.detail_per_radius.min > 0.0;
       }},
      {"--pause-ms", [&](const std::string& v) { return parse_range(v, &o.strokes.pause_ms); }},
      {"--dab-kind",
       [&](const std::string& v) {
         if (v == "ray")
           o.strokes.dab_kind = DabKind::kRay;
         else if (v == "point")
           o.strokes.dab_kind = DabKind::kPoint;
         else
           return false;
         return true;
       }},
      {"--replica", replica_mode},
      // note: --mirror is the old name, kept so existing command lines still work
      {"--mirror",
       [&](const std::string& v) {
         std::cerr << "sculpt-load: warning: --mirror is deprecated, use --replica\n";
         return replica_mode(v);
       }},
      {"--ramp-p99-ms", positive_optional(&o.ramp_p99_ms)},
      {"--ramp-factor",
       [&](const std::string& v) {
         return parse_double(v, &o.ramp_factor) && o.ramp_factor > 1.0;
       }},
      {"--step-seconds", positive_double(&o.step_s)},
      {"--ramp-max-rate", positive_double(&o.ramp_max_rate)},
      {"--ramp-max-steps", positive_int(&o.ramp_max_steps)},
      {"--json",
       [&](const std::string& v) {
         o.json_path = v;
         return !v.empty();
       }},
      {"--max-p99-ms", positive_optional(&o.max_p99_ms)},
      {"--server-pid",
       [&](const std::string& v) {
         std::uint64_t n = 0;
         if (!parse_u64(v, &n) || n == 0 || n > 0x7fffffff) return false;
         o.server_pid = static_cast<pid_t>(n);
         return true;
       }},
      {"--drain-timeout", positive_double(&o.drain_timeout_s)},
  };
  for (int i = 1; i < argc; ++i) {
    std::string flag = argv[i];
    std::optional<std::string> value;
    if (const std::size_t eq = flag.find('=');
        flag.rfind("--", 0) == 0 && eq != std::string::npos) {
      value = flag.substr(eq + 1);
      flag = flag.substr(0, eq);
    }
    if (flag == "--help" || flag == "-h") {
      *help = true;
      return Options{};
    }
    if (flag == "--ramp" || flag == "--quiet" || flag == "--tls") {
      if (value) {
        *error = flag + " takes no value";
        return std::nullopt;
      }
      if (flag == "--ramp")
        o.ramp = true;
      else if (flag == "--tls")
        o.tls = true;
      else
        o.progress = false;
      continue;
    }
    const auto it = with_value.find(flag);
    if (it == with_value.end()) {
      *error = "unknown flag " + flag;
      return std::nullopt;
    }
    if (!value) {
      if (i + 1 >= argc) {
        *error = flag + " needs a value";
        return std::nullopt;
      }
      value = argv[++i];
    }
    if (!it->second(*value)) {
      *error = "bad value for " + flag + ": \"" + *value + "\"";
      return std::nullopt;
    }
  }
  if (o.server.find(':') == std::string::npos) {
    *error = "--server must be HOST:PORT, got \"" + o.server + "\"";
    return std::nullopt;
  }
  client::ChannelOptions channel;
  channel.tls = o.tls;
  channel.ca_file = o.ca_file;
  if (std::string why = client::check_channel_options(channel); !why.empty()) {
    *error = why;
    return std::nullopt;
  }
  if (o.ramp && o.dabs) {
    *error = "--dabs does not combine with --ramp (each step lasts --step-seconds)";
    return std::nullopt;
  }
  if (!o.keys.empty() && o.keys.size() != o.session_ids.size()) {
    *error = "give one --key per --session (" + std::to_string(o.session_ids.size()) +
             " sessions, " + std::to_string(o.keys.size()) + " keys)";
    return std::nullopt;
  }
  if (!o.session_ids.empty()) o.sessions = static_cast<int>(o.session_ids.size());
  return o;
}

}  // namespace sculpt::load
