// watch: follow a session as a viewer, one line per second.

#include <signal.h>

#include <atomic>
#include <cstdio>
#include <iostream>
#include <thread>

#include "cli/common.h"
#include "lib/connection.h"

namespace sculpt::cli {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

namespace {

constexpr const char* kWatchUsage =
    "usage: sculpt-client [--server HOST:PORT] watch ID [--seconds N]   (with the global --key "
    "KEY)\n"
    "Follows session ID as a viewer and prints one line per second on stdout:\n"
    "  t=SECONDS seq=SEQ deltas=N chunks=N bytes=N faces=N\n"
    "(deltas, chunks updated and bytes received in that second; seq and faces of the\n"
    "replica). Stops after N seconds, or on Ctrl+C. Reconnects after a dropped stream.\n";

std::atomic<bool> g_stop{false};

void on_signal(int) { g_stop = true; }

}  // namespace

int cmd_watch(const GlobalOptions& g, Args args) {
  std::string error;
  if (!args.parse({"--seconds"}, {"--help"}, &error)) return usage_error(error, kWatchUsage);
  if (args.has("--help")) {
    std::cout << kWatchUsage;
    return kExitOk;
  }
  if (args.positionals().size() != 1) return usage_error("watch wants one session ID", kWatchUsage);
  const std::string id = args.positionals()[0];
  long long seconds = 0;  // 0: until Ctrl+C
  if (const auto v = args.value("--seconds")) {
    const auto n = parse_number(*v);
    if (!n || *n < 1 || *n != static_cast<double>(static_cast<long long>(*n)))
      return usage_error("--seconds wants a whole number >= 1, got \"" + *v + "\"", kWatchUsage);
    seconds = static_cast<long long>(*n);
  }

  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);

  client::ConnectionOptions o;
  o.target = g.server;
  o.channel = g.channel;
  o.session_id = id;
  o.key = g.key;
  o.operator_token = g.operator_token;
  o.viewer = true;
  o.open_timeout = g.timeout;
  grpc::Status st;
  std::unique_ptr<client::Connection> conn = client::Connection::open(o, &st);
  if (!conn) return report_status(g, "Watch " + id, st);
  client::ConnectionStats prev = conn->stats();
  std::cerr << "watching session " << id << " on " << g.server << ": seq " << prev.seq << ", "
            << prev.faces << " faces, " << prev.chunks << " chunks"
            << (seconds ? " for " + std::to_string(seconds) + " s" : std::string(" (Ctrl+C stops)"))
            << "\n";

  const auto started = Clock::now();
  client::ConnectionState last_state = client::ConnectionState::kLive;
  for (long long k = 1; seconds == 0 || k <= seconds; ++k) {
    const auto at = started + std::chrono::seconds(k);
    while (!g_stop && Clock::now() < at) {
      std::this_thread::sleep_for(std::min<Clock::duration>(milliseconds(50), at - Clock::now()));
    }
    if (g_stop) break;
    const client::ConnectionStats s = conn->stats();
    const client::ConnectionState state = conn->state();
    std::printf("t=%lld seq=%llu deltas=%llu chunks=%llu bytes=%llu faces=%zu%s\n", k,
                static_cast<unsigned long long>(s.seq),
                static_cast<unsigned long long>(s.deltas - prev.deltas),
                static_cast<unsigned long long>(s.chunks_updated - prev.chunks_updated),
                static_cast<unsigned long long>(s.bytes_received - prev.bytes_received), s.faces,
                state == client::ConnectionState::kReconnecting ? " (reconnecting)" : "");
    std::fflush(stdout);
    if (state != last_state && state == client::ConnectionState::kLive)
      std::cerr << "sculpt-client: reconnected (" << s.resumed_with_delta
                << " resumes with a delta, " << s.resumed_with_snapshot << " with a snapshot)\n";
    last_state = state;
    if (state == client::ConnectionState::kFailed) {
      const grpc::Status why = conn->final_status();
      conn->close();
      return report_status(g, "Watch " + id, why);
    }
    prev = s;
  }
  conn->close(std::chrono::seconds(2));
  return kExitOk;
}

}  // namespace sculpt::cli
