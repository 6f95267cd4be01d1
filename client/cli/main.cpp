// sculpt-client: the command-line client of sculpt-server (docs/client.md).
//
//   sculpt-client [--server HOST:PORT] [--timeout SECONDS] COMMAND [ARGS]
//
// Exit codes: 0 ok, 1 failed at runtime (a server error such as NOT_FOUND, a refused event,
// a checksum mismatch), 2 bad usage or bad input, 3 server unreachable.

#include <iostream>
#include <string>
#include <vector>

#include "cli/common.h"
#include "wire/token_file.h"

namespace {

using namespace sculpt::cli;

constexpr const char* kUsage =
    "usage: sculpt-client [--server HOST:PORT] [--tls [--ca FILE]] [--timeout SECONDS]\n"
    "                     [--key KEY] [--admin-token-file FILE] COMMAND [ARGS]\n"
    "\n"
    "The command-line client of sculpt-server (docs/client.md).\n"
    "\n"
    "commands:\n"
    "  create NAME (--primitive SPEC | --mesh FILE)\n"
    "                 create a session on a primitive (icosphere:N, cube, plane, torus,\n"
    "                 optionally @x,y,z) or an .obj/.ply/.drc file; prints its id, its\n"
    "                 editor key and its viewer key on one line\n"
    "  list [--json]  every live session (needs --admin-token-file)\n"
    "  info ID [--json]\n"
    "                 one session: seq, faces, participants, mesh fingerprint, replica checksum\n"
    "  export ID --format ply|obj|draco --out FILE\n"
    "                 write the session's current mesh to FILE\n"
    "  replay ID --strokes FILE [--rate DABS_PER_S] [--name NAME] [--json]\n"
    "                 stream a stroke file into the session (dabs paced at the rate, default\n"
    "                 60; 0 = unpaced), wait for every answer, check the replica's checksum\n"
    "                 against the server's; print events, answers and dab latencies\n"
    "  watch ID [--seconds N]\n"
    "                 follow a session: one line per second (deltas, chunks updated, bytes,\n"
    "                 faces, seq) until N seconds passed or Ctrl+C\n"
    "  delete ID      delete the session (its editor key or the operator token)\n"
    "\n"
    "options:\n"
    "  --server HOST:PORT  the server's gRPC address (default 127.0.0.1:50051)\n"
    "  --tls               speak TLS (a server started with --tls-cert); the server's name\n"
    "                      (HOST) must match its certificate\n"
    "  --ca FILE           PEM certificate(s) to verify the server with (its CA, or its\n"
    "                      self-signed certificate); default: the system's roots\n"
    "  --timeout SECONDS   deadline of each request and bound of each wait (default 10)\n"
    "  --key KEY           the key of the session the command names: the editor key to\n"
    "                      replay or delete, either key to info, export or watch\n"
    "  --admin-token-file FILE  the operator token, the file's first line (list, and any\n"
    "                      session without its key)\n"
    "  -h, --help          this text; `sculpt-client COMMAND --help` for one command\n"
    "\n"
    "exit status: 0 ok; 1 failed at runtime (a server error such as NOT_FOUND, a refused or\n"
    "lost event, a checksum mismatch); 2 bad usage, a bad input file, or a request the server\n"
    "refused as INVALID_ARGUMENT; 3 the server cannot be reached\n";

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  GlobalOptions g;
  std::size_t i = 0;
  // global options come before the command
  for (; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "-h" || a == "--help") {
      std::cout << kUsage;
      return kExitOk;
    }
    if (a.rfind("--", 0) != 0) break;
    if (a == "--tls") {
      g.channel.tls = true;
      continue;
    }
    const std::size_t eq = a.find('=');
    const std::string flag = a.substr(0, eq);
    std::string value;
    if (flag != "--server" && flag != "--timeout" && flag != "--ca" && flag != "--key" &&
        flag != "--admin-token-file")
      return usage_error("unknown option " + flag, kUsage);
    if (eq != std::string::npos) {
      value = a.substr(eq + 1);
    } else if (i + 1 < args.size()) {
      value = args[++i];
    } else {
      return usage_error(flag + " needs a value", kUsage);
    }
    if (flag == "--server") {
      if (value.empty() || value.find(':') == std::string::npos)
        return usage_error("--server wants HOST:PORT, got \"" + value + "\"", kUsage);
      g.server = value;
    } else if (flag == "--key") {
      if (value.empty()) return usage_error("--key wants a session key", kUsage);
      g.key = value;
    } else if (flag == "--admin-token-file") {
      std::string error;
      if (!sculpt::wire::read_token_file(value, &g.operator_token, &error))
        return usage_error(error, kUsage);
    } else if (flag == "--ca") {
      if (value.empty()) return usage_error("--ca needs a FILE", kUsage);
      g.channel.ca_file = value;
    } else {
      const auto seconds = parse_number(value);
      if (!seconds || *seconds <= 0 || *seconds > 86400)
        return usage_error("--timeout wants seconds in (0, 86400], got \"" + value + "\"", kUsage);
      g.timeout = std::chrono::milliseconds(static_cast<long long>(*seconds * 1000.0));
    }
  }
  if (const std::string why = sculpt::client::check_channel_options(g.channel); !why.empty())
    return usage_error(why, kUsage);
  if (i >= args.size()) return usage_error("no command given", kUsage);
  const std::string command = args[i];
  Args rest(
      std::vector<std::string>(args.begin() + static_cast<std::ptrdiff_t>(i) + 1, args.end()));
  if (command == "create") return cmd_create(g, std::move(rest));
  if (command == "list") return cmd_list(g, std::move(rest));
  if (command == "info") return cmd_info(g, std::move(rest));
  if (command == "export") return cmd_export(g, std::move(rest));
  if (command == "delete") return cmd_delete(g, std::move(rest));
  if (command == "replay") return cmd_replay(g, std::move(rest));
  if (command == "watch") return cmd_watch(g, std::move(rest));
  if (command == "help") {
    std::cout << kUsage;
    return kExitOk;
  }
  return usage_error("unknown command \"" + command + "\"", kUsage);
}
