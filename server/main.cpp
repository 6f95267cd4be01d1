// sculpt-server: the sculpting service, and its offline runner.
//
//   sculpt-server [serve] [--bind ADDR] [--grpc-port N] [--http-port N] [--store LOCATION] ...
//   sculpt-server replay --base SPEC [--base SPEC ...] --strokes FILE [--out FILE] [--stats]
//   sculpt-server --help
//
// Exit codes: 0 success (serve: stopped by SIGTERM or SIGINT), 1 the result could not be
// written / the server could not start, 2 bad usage or bad input (serve: a store that cannot
// be opened).

#include <google/protobuf/stubs/common.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cstdlib>
#include <iostream>
#include <string>
#include <string_view>
#include <vector>

#include "net/routing.h"
#include "net/server.h"
#include "replay/log_replay.h"
#include "replay/replay.h"
#include "store/session_store.h"
#include "telemetry/log.h"
#include "wire/token_file.h"

namespace {

constexpr std::string_view kUsage =
    "usage:\n"
    "  sculpt-server [serve] [OPTIONS]\n"
    "  sculpt-server replay --base SPEC [--base SPEC ...] --strokes FILE [--out FILE] [--stats]\n"
    "                       [--checkpoint-every N]\n"
    "  sculpt-server replay --store LOCATION --session ID [--checkpoint-every N]\n"
    "  sculpt-server --help\n"
    "\n"
    "serve runs the sculpting service (docs/server.md) until SIGTERM or SIGINT:\n"
    "  --bind ADDR                 listen address (default 127.0.0.1; 0.0.0.0 for all)\n"
    "  --grpc-port N               gRPC port (default 50051; 0 picks a free one)\n"
    "  --http-port N               HTTP port: the page, /ws, /metrics (default 8080; 0: free)\n"
    "  --web-dir DIR               the built web page (default ./web/dist if present)\n"
    "  --tls-cert FILE             TLS on both ports (gRPC, HTTPS/WSS): PEM certificate chain\n"
    "  --tls-key FILE              its PEM private key (unencrypted); both or neither\n"
    "  --allow-origin ORIGIN       another origin whose pages may open /ws (repeatable; e.g.\n"
    "                              https://sculpt.example.org); default: the server's own\n"
    "  --keepalive-seconds N       gRPC pings and KeepAlive messages on idle streams, WebSocket\n"
    "                              pings, after N s of silence, for proxies (default 20; 0: off)\n"
    "  --store LOCATION            where sessions are kept: sqlite:DIR (one SQLite file,\n"
    "                              DIR/sculpt.db) or postgresql://USER:PASSWORD@HOST:PORT/DB\n"
    "                              (a libpq URI: replicas sharing one database; docs/cluster.md)\n"
    "                              (default sqlite:./sculpt-data)\n"
    "  --data-dir DIR              the same as --store sqlite:DIR (not with --store)\n"
    "  --tick-hz N                 delta flushes per second per session (default 60)\n"
    "  --threads N                 session worker threads (default: one per core)\n"
    "  --max-sessions N            (default 64)\n"
    "  --max-faces N               faces per session (default 5000000)\n"
    "  --max-upload-bytes N        uploaded base mesh size (default 67108864)\n"
    "  --max-events-per-second N   per client (default 1000, burst of the same size)\n"
    "  --max-creates-per-hour N    sessions one caller address may create per hour\n"
    "                              (default 8; 0: no limit; the operator is exempt)\n"
    "  --admin-token-file FILE     the operator token is FILE's first line: it lists, opens\n"
    "                              and deletes every session (default: no operator)\n"
    "  --open                      no keys needed: anyone may list, join, sculpt and delete\n"
    "                              (the behaviour before keys, for a trusted network only)\n"
    "  --idle-unload SECONDS       drop a session from memory after this long with nobody in it\n"
    "                              (it stays listed and reloads on demand; default: never)\n"
    "  --max-engine-ms-per-second N  engine time per participant, ms per second (default\n"
    "                              250, burst of 2 s of it): its dabs beyond it are refused\n"
    "  --max-queued-events N       a participant's events not yet applied (default 128)\n"
    "  --max-dab-ms N              a dab estimated above N ms of engine time is refused\n"
    "                              (default 50)\n"
    "  --max-memory BYTES          the sessions' estimated memory; new sessions and dabs that\n"
    "                              could refine past it are refused (default: 3/4 of RAM)\n"
    "  --checkpoint-every N        events between checkpoints (default 20000;\n"
    "                              --snapshot-every N is its deprecated old name)\n"
    "  --position-bits N           quantization of delta positions, 14..24 (default 14)\n"
    "  --encode-speed N            Draco speed of chunk encodes, 0..10 (default 7; 10 is about\n"
    "                              2x faster to encode and 2.5x to 5x bigger)\n"
    "  --log-level LEVEL           debug, info, warn or error (default info)\n"
    "a replica of a cluster (docs/cluster.md; on by --replica-id or a PostgreSQL --store):\n"
    "  --replica-id ID             this replica's name, [A-Za-z0-9_-]{1,64} (default:\n"
    "                              HOSTNAME-GRPCPORT, or -PID on --grpc-port 0); it serves a\n"
    "                              session only under its lease\n"
    "  --advertise HOST:PORT       the gRPC address clients are pointed to when another\n"
    "                              replica asks them (default: the bind address or the host\n"
    "                              name, and --grpc-port)\n"
    "  --lease-ttl SECONDS         a session's lease; a dead replica's sessions move after\n"
    "                              at most this long (default 2; it renews every ttl/4 and\n"
    "                              stops serving at 3/4 of it without a renewal)\n"
    "  --idle-release SECONDS      release a session nobody used this long (default 60)\n"
    "  --checkpoint-seconds S      also checkpoint a session after S seconds with events, so a\n"
    "                              takeover replays a short log (default 10; 0: by count only)\n"
    "\n"
    "replay applies a stroke file (JSON Lines of sculpt.v1.StrokeEvent, see\n"
    "docs/stroke-files.md) to a base mesh and prints a JSON report on stdout.\n"
    "  --base SPEC     icosphere:N[@x,y,z] (N in 0..9), cube[@x,y,z], plane[@x,y,z],\n"
    "                  torus[@x,y,z], or an .obj/.ply/.off file; repeat to add disjoint\n"
    "                  components\n"
    "  --strokes FILE  the stroke file\n"
    "  --out FILE      write the result mesh (.obj, .ply or .off)\n"
    "  --stats         add per-operator times, operator counts and stroked-region quality\n"
    "  --checkpoint-every N  rebase the mesh where serve --checkpoint-every N checkpoints a\n"
    "                  session, to reproduce that session's mesh bit for bit\n"
    "replay --store replays a stored session's whole log on its base (its checkpoints\n"
    "ignored) and prints its fingerprint and the log's lease epochs (docs/cluster.md).\n"
    "  --store LOCATION  a --data-dir, sqlite:DIR or postgresql://... (serve --store)\n"
    "  --session ID      the session\n"
    "\n"
    "exit status: 0 ok, 1 the result could not be written or the server could not start,\n"
    "2 bad usage or bad input (serve: also a store that cannot be opened)\n";

int usage_error(const std::string& why) {
  std::cerr << "sculpt-server: " << why << "\n\n" << kUsage;
  return 2;
}

// Parses the flags after "replay". Accepts "--flag VALUE" and "--flag=VALUE".
int replay_main(const std::vector<std::string_view>& args) {
  sculpt::replay::ReplayOptions options;
  sculpt::replay::LogReplayOptions log_options;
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
    } else if (flag == "--checkpoint-every") {
      std::string text;
      if (!take_value(text)) return usage_error("--checkpoint-every needs N");
      const auto [end, ec] =
          std::from_chars(text.data(), text.data() + text.size(), options.checkpoint_every);
      if (ec != std::errc() || end != text.data() + text.size())
        return usage_error("--checkpoint-every needs a whole number, got '" + text + "'");
    } else if (flag == "--stats") {
      if (has_inline) return usage_error("--stats takes no value");
      options.stats = true;
    } else if (flag == "--store") {
      if (!take_value(log_options.store) || log_options.store.empty())
        return usage_error("--store needs a LOCATION");
    } else if (flag == "--session") {
      if (!take_value(log_options.session_id) || log_options.session_id.empty())
        return usage_error("--session needs an ID");
    } else {
      return usage_error("unknown replay option '" + std::string(args[i]) + "'");
    }
  }
  if (!log_options.store.empty() || !log_options.session_id.empty()) {
    if (log_options.store.empty() || log_options.session_id.empty())
      return usage_error("replay of a stored log needs --store LOCATION and --session ID");
    if (!options.bases.empty() || have_strokes || options.stats || !options.out_path.empty())
      return usage_error("replay --store takes only --session and --checkpoint-every");
    if (options.checkpoint_every > 0) log_options.checkpoint_every = options.checkpoint_every;
    return sculpt::replay::run_log_replay(log_options, std::cout, std::cerr);
  }
  if (options.bases.empty()) return usage_error("replay needs at least one --base SPEC");
  if (!have_strokes || options.strokes_path.empty()) {
    return usage_error("replay needs --strokes FILE");
  }
  return sculpt::replay::run_replay(options, std::cout, std::cerr);
}

// "--flag VALUE" or "--flag=VALUE" at args[i]; advances i past the value.
struct FlagReader {
  explicit FlagReader(const std::vector<std::string_view>& a) : args(a) {}
  const std::vector<std::string_view>& args;
  std::size_t i = 0;
  std::string_view flag;
  std::string_view inline_value;
  bool has_inline = false;

  bool next() {
    if (i >= args.size()) return false;
    flag = args[i];
    has_inline = false;
    if (flag.starts_with("--")) {
      if (const std::size_t eq = flag.find('='); eq != std::string_view::npos) {
        inline_value = flag.substr(eq + 1);
        flag = flag.substr(0, eq);
        has_inline = true;
      }
    }
    return true;
  }
  bool value(std::string& out) {
    if (has_inline) {
      out = std::string(inline_value);
      return true;
    }
    if (i + 1 >= args.size()) return false;
    out = std::string(args[++i]);
    return true;
  }
  template <class T>
  bool number(T& out, T min, T max) {
    std::string text;
    if (!value(text)) return false;
    T v{};
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (ec != std::errc() || end != text.data() + text.size() || v < min || v > max) return false;
    out = v;
    return true;
  }
};

int serve_main(const std::vector<std::string_view>& args) {
  sculpt::net::ServeOptions o;
  double lease_ttl_s = 2.0, idle_release_s = 60.0, checkpoint_s = 10.0;
  std::string store_flag;  // --store or --data-dir, whichever came
  FlagReader r(args);
  for (; r.next(); ++r.i) {
    const std::string_view f = r.flag;
    bool ok = true;
    std::string text;
    if (f == "--help" || f == "-h") {
      std::cout << kUsage;
      return 0;
    } else if (f == "--bind") {
      ok = r.value(o.bind_address) && !o.bind_address.empty();
    } else if (f == "--grpc-port") {
      ok = r.number<std::uint16_t>(o.grpc_port, 0, 65535);
    } else if (f == "--http-port") {
      ok = r.number<std::uint16_t>(o.http_port, 0, 65535);
    } else if (f == "--web-dir") {
      ok = r.value(o.web_dir) && !o.web_dir.empty();
    } else if (f == "--tls-cert") {
      ok = r.value(o.tls_cert_file) && !o.tls_cert_file.empty();
    } else if (f == "--tls-key") {
      ok = r.value(o.tls_key_file) && !o.tls_key_file.empty();
    } else if (f == "--allow-origin") {
      ok = r.value(text) && !text.empty();
      if (ok) o.allowed_origins.push_back(text);
    } else if (f == "--keepalive-seconds") {
      int seconds = 0;
      ok = r.number<int>(seconds, 0, 3600);
      if (ok) o.keepalive = std::chrono::seconds(seconds);
    } else if (f == "--store" || f == "--data-dir") {
      if (!store_flag.empty())
        return usage_error(std::string(f) + " after " + store_flag + ": give one");
      store_flag = f;
      ok = r.value(text) && !text.empty();
      o.registry.store = f == "--data-dir" ? "sqlite:" + text : text;
    } else if (f == "--tick-hz") {
      ok = r.number<double>(o.registry.tick_hz, 1.0, 1000.0);
    } else if (f == "--threads") {
      ok = r.number<std::size_t>(o.registry.threads, 1, 256);
    } else if (f == "--max-sessions") {
      ok = r.number<std::size_t>(o.registry.max_sessions, 1, 1'000'000);
    } else if (f == "--max-faces") {
      ok = r.number<std::size_t>(o.registry.session.max_session_faces, 1, 100'000'000);
    } else if (f == "--max-upload-bytes") {
      ok = r.number<std::size_t>(o.registry.max_upload_bytes, 1, std::size_t{1} << 30);
    } else if (f == "--max-events-per-second") {
      ok = r.number<double>(o.registry.session.max_events_per_second, 1.0, 1e6);
    } else if (f == "--max-creates-per-hour") {
      ok = r.number<std::size_t>(o.max_creates_per_hour, 0, 1'000'000);
    } else if (f == "--admin-token-file") {
      std::string error;
      ok = r.value(text) && !text.empty();
      if (ok && !sculpt::wire::read_token_file(text, &o.access.operator_token, &error))
        return usage_error(error);
    } else if (f == "--open") {
      ok = !r.has_inline;
      o.access.open = true;
    } else if (f == "--idle-unload") {
      double seconds = 0;
      ok = r.number<double>(seconds, 0.001, 1e7);
      if (ok)
        o.registry.idle_unload = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
            std::chrono::duration<double>(seconds));
    } else if (f == "--max-engine-ms-per-second") {
      ok = r.number<double>(o.registry.session.work.engine_ms_per_second, 1.0, 1e6);
    } else if (f == "--max-queued-events") {
      ok = r.number<std::size_t>(o.registry.session.work.max_queued_events, 1, 1'000'000);
    } else if (f == "--max-dab-ms") {
      ok = r.number<double>(o.registry.session.max_dab_ms, 0.1, 1e6);
    } else if (f == "--max-memory") {
      ok = r.number<std::uint64_t>(o.registry.max_memory_bytes, 1, UINT64_MAX);
    } else if (f == "--checkpoint-every" || f == "--snapshot-every") {
      // note: --snapshot-every is the old name, kept so existing command lines still work
      if (f == "--snapshot-every")
        sculpt::telemetry::log(sculpt::telemetry::Level::kWarn, "deprecated flag",
                               {{"flag", "--snapshot-every"}, {"use", "--checkpoint-every"}});
      ok = r.number<std::uint64_t>(o.registry.session.checkpoint_every, 1, UINT64_MAX);
    } else if (f == "--position-bits") {
      ok = r.number<int>(o.registry.session.position_bits, 14, 24);
    } else if (f == "--encode-speed") {
      ok = r.number<int>(o.registry.session.encode_speed, 0, 10);
    } else if (f == "--replica-id") {
      ok = r.value(o.registry.ownership.replica_id) &&
           sculpt::store::is_valid_id(o.registry.ownership.replica_id);
    } else if (f == "--advertise") {
      ok = r.value(o.registry.ownership.advertise) && !o.registry.ownership.advertise.empty() &&
           o.registry.ownership.advertise.size() <= sculpt::store::kMaxAddressBytes;
    } else if (f == "--lease-ttl") {
      ok = r.number<double>(lease_ttl_s, 0.05, 3600);
    } else if (f == "--idle-release") {
      ok = r.number<double>(idle_release_s, 0.001, 1e7);
    } else if (f == "--checkpoint-seconds") {
      ok = r.number<double>(checkpoint_s, 0, 1e7);
    } else if (f == "--log-level") {
      ok = r.value(text);
      if (ok) {
        if (text == "debug")
          sculpt::telemetry::set_min_level(sculpt::telemetry::Level::kDebug);
        else if (text == "info")
          sculpt::telemetry::set_min_level(sculpt::telemetry::Level::kInfo);
        else if (text == "warn")
          sculpt::telemetry::set_min_level(sculpt::telemetry::Level::kWarn);
        else if (text == "error")
          sculpt::telemetry::set_min_level(sculpt::telemetry::Level::kError);
        else
          ok = false;
      }
    } else {
      return usage_error("unknown serve option '" + std::string(args[r.i]) + "'");
    }
    if (!ok) return usage_error("bad or missing value for " + std::string(f));
  }

  // a replica of a cluster: a shared store, or named so
  auto& own = o.registry.ownership;
  if (own.replica_id.empty() && o.registry.store.starts_with("postgres")) {
    // note: on --grpc-port 0 the port is not known yet: the process id tells replicas apart
    own.replica_id = sculpt::net::default_replica_id(
        o.grpc_port != 0 ? o.grpc_port : static_cast<std::uint16_t>(getpid() % 65536));
  }
  // note: one name for both: the leases' owner and the x-sculpt-replica of every reply
  if (own.enabled()) o.replica_id = own.replica_id;
  if (own.enabled()) {
    using Duration = std::chrono::steady_clock::duration;
    own.lease_ttl =
        std::chrono::duration_cast<Duration>(std::chrono::duration<double>(lease_ttl_s));
    if (own.advertise.empty() && o.grpc_port != 0) {
      char host[256] = {};
      const bool any = o.bind_address == "0.0.0.0" || o.bind_address == "::";
      if (any && gethostname(host, sizeof host - 1) != 0) host[0] = '\0';
      own.advertise =
          (any ? std::string(host) : o.bind_address) + ":" + std::to_string(o.grpc_port);
    }
    if (o.registry.idle_unload == Duration::zero())
      o.registry.idle_unload =
          std::chrono::duration_cast<Duration>(std::chrono::duration<double>(idle_release_s));
    o.registry.session.checkpoint_interval =
        std::chrono::duration_cast<Duration>(std::chrono::duration<double>(checkpoint_s));
  }

  // note: the bucket holds two seconds of budget (a stroke file replayed at full speed
  // fits), and always room for the largest dab admitted
  o.registry.session.work.burst_ms =
      std::max(2 * o.registry.session.work.engine_ms_per_second, o.registry.session.max_dab_ms);

  // note: block the stop signals before any thread starts, so every thread inherits the
  // mask and only sigwait() below receives them
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  signal(SIGPIPE, SIG_IGN);

  std::string error;
  // note: the store is opened once on its own first, so that a bad --store (a malformed URI,
  // a refused password, a missing database, a newer schema) is one line and exit status 2,
  // apart from a server that cannot start (1); the registry then opens it again
  if (!sculpt::store::SessionStore::open(o.registry.store, &error)) {
    sculpt::telemetry::log(sculpt::telemetry::Level::kError, "cannot open the store",
                           {{"error", error}});
    return 2;
  }
  auto server = sculpt::net::SculptServer::start(o, &error);
  if (!server) {
    sculpt::telemetry::log(sculpt::telemetry::Level::kError, "cannot start", {{"error", error}});
    return 1;
  }
  int sig = 0;
  sigwait(&stop_signals, &sig);
  sculpt::telemetry::log(sculpt::telemetry::Level::kInfo, "signal",
                         {{"signal", sig == SIGTERM ? "SIGTERM" : "SIGINT"}});
  server->shutdown();
  if (const std::size_t creating = server->creations_in_flight(); creating > 0) {
    // note: the stop stays within 3 s: a creation's build is not waited for (its caller has
    // had UNAVAILABLE, nothing of it was acknowledged, the store is crash-safe)
    sculpt::telemetry::log(sculpt::telemetry::Level::kInfo, "exit without waiting",
                           {{"creations_in_flight", creating}});
    std::_Exit(0);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  GOOGLE_PROTOBUF_VERIFY_VERSION;
  const std::vector<std::string_view> args(argv + 1, argv + argc);
  int rc = 2;
  if (args.empty() || (args[0].starts_with("--") && args[0] != "--help")) {
    rc = serve_main(args);
  } else if (args[0] == "serve") {
    rc = serve_main({args.begin() + 1, args.end()});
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
