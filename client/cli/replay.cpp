// replay: stream a stroke file into a session and verify the replica against the server.

#include <cmath>
#include <iostream>
#include <map>
#include <sstream>
#include <thread>

#include "cli/common.h"
#include "lib/connection.h"
#include "wire/stroke_file.h"

namespace sculpt::cli {

namespace v1 = sculpt::v1;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

namespace {

constexpr const char* kReplayUsage =
    "usage: sculpt-client [--server HOST:PORT] replay ID --strokes FILE [--rate DABS_PER_S]\n"
    "                     [--name NAME] [--json]   (with the global --key EDITOR_KEY)\n"
    "Streams a stroke file (JSON Lines of sculpt.v1.StrokeEvent, docs/stroke-files.md) into\n"
    "session ID as participant NAME (default sculpt-client): dabs paced at DABS_PER_S\n"
    "(default 60; 0 sends as fast as the answers come, at most 64 unanswered), every other\n"
    "event at once. Then waits for every Ack/EventError, waits until the replica reaches the\n"
    "session's seq and compares the replica's checksum with the server's. Prints a summary:\n"
    "events, answers, dab latency (send -> the delta naming the dab) p50/p90/p99/max in ms,\n"
    "bytes received.\n"
    "  --json  print the summary as one JSON object\n"
    "Exit 1 when an event was refused or lost or the checksums differ; 2 for a bad file\n"
    "(FILE:LINE: message).\n";

// Events in flight at most (bounds the server's per-client rate limit and our memory).
constexpr std::uint64_t kWindow = 64;

struct Latency {
  double p50 = 0, p90 = 0, p99 = 0, max = 0, mean = 0;
  std::size_t n = 0;
};

Latency summarize(const std::vector<double>& v) {
  Latency l;
  l.n = v.size();
  if (v.empty()) return l;
  l.p50 = quantile(v, 0.5);
  l.p90 = quantile(v, 0.9);
  l.p99 = quantile(v, 0.99);
  l.max = quantile(v, 1.0);
  double sum = 0;
  for (const double x : v) sum += x;
  l.mean = sum / static_cast<double>(v.size());
  return l;
}

std::string fixed(double v, int digits = 2) {
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(digits);
  o << v;
  return o.str();
}

std::string latency_json(const Latency& l) {
  return "{\"n\":" + std::to_string(l.n) + ",\"p50\":" + fixed(l.p50, 3) +
         ",\"p90\":" + fixed(l.p90, 3) + ",\"p99\":" + fixed(l.p99, 3) +
         ",\"max\":" + fixed(l.max, 3) + ",\"mean\":" + fixed(l.mean, 3) + "}";
}

}  // namespace

int cmd_replay(const GlobalOptions& g, Args args) {
  std::string error;
  if (!args.parse({"--strokes", "--rate", "--name"}, {"--help", "--json"}, &error))
    return usage_error(error, kReplayUsage);
  if (args.has("--help")) {
    std::cout << kReplayUsage;
    return kExitOk;
  }
  if (args.positionals().size() != 1)
    return usage_error("replay wants one session ID", kReplayUsage);
  const std::string id = args.positionals()[0];
  const auto strokes_path = args.value("--strokes");
  if (!strokes_path || strokes_path->empty())
    return usage_error("replay needs --strokes FILE", kReplayUsage);
  double rate = 60.0;
  if (const auto r = args.value("--rate")) {
    const auto v = parse_number(*r);
    if (!v || *v > 1e6)
      return usage_error("--rate wants dabs per second in [0, 1e6], got \"" + *r + "\"",
                         kReplayUsage);
    rate = *v;
  }
  const std::string name = args.value("--name").value_or("sculpt-client");
  if (name.empty() || name.size() > 64)
    return usage_error("--name wants 1..64 bytes", kReplayUsage);
  const bool json = args.has("--json");

  // the whole file is checked before anything is sent
  // note: only the syntax; the server judges the values and answers with an EventError
  wire::StrokeFile file;
  if (const wire::StrokeFileStatus s = wire::read_stroke_file(*strokes_path, file); !s)
    return fail(kExitBadInput, s.message);

  client::SessionClient c = connect(g, id);
  {
    const auto info = c.get_session(id, g.timeout);
    if (!info.ok()) return report_status(g, "GetSession " + id, info.status, c.channel().get());
  }
  client::ConnectionOptions o;
  o.target = g.server;
  o.channel = g.channel;
  o.session_id = id;
  o.key = g.key;
  o.operator_token = g.operator_token;
  o.display_name = name;
  o.open_timeout = g.timeout;
  grpc::Status st;
  std::unique_ptr<client::Connection> conn = client::Connection::open(o, &st);
  if (!conn) return report_status(g, "Join " + id, st);

  // send: dabs at the rate, everything else at once, at most kWindow unanswered
  std::map<std::uint64_t, std::size_t> line_of;  // client_seq -> line
  std::vector<std::pair<std::size_t, std::string>> not_sent;
  std::size_t dabs = 0;
  const auto started = Clock::now();
  for (const wire::StrokeFileEvent& l : file.events) {
    if (l.event.has_dab() && rate > 0) {
      std::this_thread::sleep_until(
          started + std::chrono::duration_cast<Clock::duration>(
                        std::chrono::duration<double>(static_cast<double>(dabs) / rate)));
    }
    const bool room = conn->wait_until(
        [](const client::ConnectionStats& s) {
          return s.events_sent < s.acks + s.errors + s.lost + kWindow;
        },
        g.timeout);
    if (!room) {
      not_sent.emplace_back(static_cast<std::size_t>(l.line),
                            "no answers to the events in flight within the timeout");
      break;
    }
    const client::SendResult r = conn->send(l.event);
    if (l.event.has_dab()) ++dabs;
    if (!r.ok()) {
      not_sent.emplace_back(static_cast<std::size_t>(l.line), "not sent: " + describe(r.status));
      continue;
    }
    line_of[r.client_seq] = static_cast<std::size_t>(l.line);
  }
  const auto sent_done = Clock::now();
  const bool all_answered = conn->wait_all_answered(g.timeout);

  // converge: the replica at the session's seq, then compare checksums (when someone else
  // sculpts meanwhile the seq moves on: ask again)
  v1::SessionInfo info;
  std::uint64_t replica_seq = 0, replica_sum = 0;
  bool compared = false;
  for (int attempt = 0; attempt < 5 && !compared; ++attempt) {
    const auto r = c.get_session(id, g.timeout);
    if (!r.ok()) return report_status(g, "GetSession " + id, r.status, c.channel().get());
    info = r.value;
    conn->wait_seq(info.seq(), g.timeout);
    std::tie(replica_seq, replica_sum) = conn->with_replica(
        [](const client::Replica& m) { return std::pair(m.seq(), m.checksum()); });
    compared = replica_seq == info.seq();
  }
  const bool match = compared && replica_sum == info.mirror_checksum();
  const double seconds = std::chrono::duration<double>(sent_done - started).count();

  // what went wrong, by file line
  std::size_t refused = 0, lost = 0, acked = 0, pending = 0;
  std::vector<std::string> problems;
  for (const auto& [cs, oc] : conn->outcomes()) {
    const std::size_t line = line_of.count(cs) ? line_of[cs] : 0;
    switch (oc.kind) {
      case client::EventOutcome::kAcked:
        ++acked;
        break;
      case client::EventOutcome::kRefused:
      case client::EventOutcome::kLost: {
        (oc.kind == client::EventOutcome::kRefused ? refused : lost)++;
        const auto code = static_cast<grpc::StatusCode>(oc.error.code());
        problems.push_back(*strokes_path + ":" + std::to_string(line) + ": " +
                           (oc.kind == client::EventOutcome::kRefused ? "refused" : "lost") + ": " +
                           client::status_code_name(code) + ": " + oc.error.message());
        break;
      }
      case client::EventOutcome::kPending:
        ++pending;
        problems.push_back(*strokes_path + ":" + std::to_string(line) + ": no answer");
        break;
    }
  }
  for (const auto& [line, why] : not_sent)
    problems.push_back(*strokes_path + ":" + std::to_string(line) + ": " + why);
  constexpr std::size_t kShown = 20;
  for (std::size_t i = 0; i < problems.size() && i < kShown; ++i)
    std::cerr << "sculpt-client: " << problems[i] << "\n";
  if (problems.size() > kShown)
    std::cerr << "sculpt-client: ... and " << problems.size() - kShown << " more\n";
  for (const std::string& e : conn->replica_errors())
    std::cerr << "sculpt-client: warning: the replica refused a message and resynced: " << e
              << "\n";

  const client::ConnectionStats s = conn->stats();
  const Latency dab_ms = summarize(conn->dab_latencies_ms());
  const Latency ack_ms = summarize(conn->ack_latencies_ms());
  conn->close(std::chrono::seconds(5));

  if (json) {
    // note: "mirror_seq" and "mirror_checksum" keep the old word for the replica (readers)
    std::cout << "{\"session\":" << json_string(id) << ",\"strokes\":" << json_string(*strokes_path)
              << ",\"events\":" << file.events.size() << ",\"sent\":" << s.events_sent
              << ",\"acked\":" << acked << ",\"refused\":" << refused << ",\"lost\":" << lost
              << ",\"unanswered\":" << pending << ",\"not_sent\":" << not_sent.size()
              << ",\"dabs\":" << dabs << ",\"rate\":" << fixed(rate, 3)
              << ",\"send_seconds\":" << fixed(seconds, 3)
              << ",\"dab_latency_ms\":" << latency_json(dab_ms)
              << ",\"ack_latency_ms\":" << latency_json(ack_ms)
              << ",\"messages_received\":" << s.messages_received
              << ",\"bytes_received\":" << s.bytes_received << ",\"snapshots\":" << s.snapshots
              << ",\"deltas\":" << s.deltas << ",\"reconnects\":" << s.reconnects
              << ",\"resumed_with_delta\":" << s.resumed_with_delta
              << ",\"resumed_with_snapshot\":" << s.resumed_with_snapshot
              << ",\"resyncs\":" << s.resyncs << ",\"seq\":" << info.seq()
              << ",\"mirror_seq\":" << replica_seq << ",\"faces\":" << info.faces()
              << ",\"mesh_fingerprint\":\"" << hex64(info.mesh_fingerprint())
              << "\",\"mirror_checksum\":\"" << hex64(replica_sum) << "\",\"server_checksum\":\""
              << hex64(info.mirror_checksum()) << "\",\"match\":" << (match ? "true" : "false")
              << "}\n";
  } else {
    std::cout << "replay " << *strokes_path << " -> session " << id << " as " << name << "\n"
              << "events    " << file.events.size() << " in the file, " << s.events_sent
              << " sent, " << acked << " acked, " << refused << " refused, " << lost << " lost, "
              << not_sent.size() << " not sent\n"
              << "dabs      " << dabs << " in " << fixed(seconds, 2) << " s ("
              << (rate > 0 ? fixed(rate, 1) + "/s" : std::string("unpaced")) << ")\n"
              << "latency   dab -> delta ms: p50 " << fixed(dab_ms.p50) << "  p90 "
              << fixed(dab_ms.p90) << "  p99 " << fixed(dab_ms.p99) << "  max " << fixed(dab_ms.max)
              << " (" << dab_ms.n << " dabs)\n"
              << "          event -> ack ms: p50 " << fixed(ack_ms.p50) << "  p90 "
              << fixed(ack_ms.p90) << "  p99 " << fixed(ack_ms.p99) << "  max " << fixed(ack_ms.max)
              << "\n"
              << "received  " << s.messages_received << " messages, " << s.bytes_received
              << " bytes (" << s.snapshots << " snapshots, " << s.deltas << " deltas)\n"
              << "link      " << s.reconnects << " reconnects (" << s.resumed_with_delta
              << " resumed with a delta, " << s.resumed_with_snapshot << " with a snapshot), "
              << s.resyncs << " resyncs\n"
              << "session   seq " << info.seq() << ", " << info.faces() << " faces, fingerprint "
              << hex64(info.mesh_fingerprint()) << "\n"
              << "checksum  replica " << hex64(replica_sum) << " at seq " << replica_seq
              << ", server " << hex64(info.mirror_checksum()) << " at seq " << info.seq() << ": "
              << (match      ? "match"
                  : compared ? "MISMATCH"
                             : "NOT COMPARED")
              << "\n";
  }
  if (!compared)
    std::cerr << "sculpt-client: the replica did not reach the session's seq " << info.seq()
              << " (it is at " << replica_seq << ")\n";
  else if (!match)
    std::cerr << "sculpt-client: checksum mismatch: the replica has " << hex64(replica_sum)
              << ", the server " << hex64(info.mirror_checksum()) << " at seq " << info.seq()
              << "\n";
  if (!all_answered)
    std::cerr << "sculpt-client: not every event was answered within the timeout\n";
  const bool ok =
      match && all_answered && refused == 0 && lost == 0 && pending == 0 && not_sent.empty();
  return ok ? kExitOk : kExitRuntime;
}

}  // namespace sculpt::cli
