#pragma once
// What the sculpt-client commands share: exit codes, global options, the flag reader,
// status reporting and number formatting. See docs/client.md.

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "lib/session_client.h"

namespace sculpt::cli {

// The process exit status (docs/client.md, "Exit codes").
enum ExitCode : int {
  kExitOk = 0,
  kExitRuntime = 1,      // a server error (NOT_FOUND, ...), a refused event, a mismatch
  kExitBadInput = 2,     // bad usage, an unreadable or malformed file, INVALID_ARGUMENT
  kExitUnreachable = 3,  // the server cannot be reached (UNAVAILABLE)
};

struct GlobalOptions {
  std::string server = "127.0.0.1:50051";
  // --tls and --ca FILE (a server started with --tls-cert)
  client::ChannelOptions channel;
  // Deadline of each unary request, bound of each wait (snapshot, answers, convergence).
  std::chrono::milliseconds timeout{10000};
  // --key: the key of the session the command names (sent as x-sculpt-key); empty: none.
  std::string key;
  // --admin-token-file: the operator token (the file's first line); empty: none.
  std::string operator_token;
};

// A client of g.server carrying g's credentials: g.key for `session_id`, the operator token.
client::SessionClient connect(const GlobalOptions& g, const std::string& session_id = {});

// The arguments of one command: positionals and --flag VALUE / --flag=VALUE / --switch.
class Args {
 public:
  Args(std::vector<std::string> args) : args_(std::move(args)) {}
  // Splits args into flags and positionals; `valued` lists the flags that take a value and
  // `switches` those that do not. False with a message on an unknown or valueless flag.
  bool parse(const std::vector<std::string>& valued, const std::vector<std::string>& switches,
             std::string* error);
  const std::vector<std::string>& positionals() const { return positionals_; }
  std::optional<std::string> value(const std::string& flag) const;
  bool has(const std::string& flag) const;

 private:
  std::vector<std::string> args_;
  std::vector<std::string> positionals_;
  std::vector<std::pair<std::string, std::string>> values_;
};

// Prints "sculpt-client: MESSAGE" and `usage` on stderr; returns kExitBadInput.
int usage_error(const std::string& message, const std::string& usage);
// Prints "sculpt-client: MESSAGE" on stderr; returns `code`.
int fail(int code, const std::string& message);
// Reports a failed request or stream (`what`, e.g. "GetSession abc") and returns its exit
// code: UNAVAILABLE (and DEADLINE_EXCEEDED before the channel ever connected) -> 3 with the
// address and gRPC's message; INVALID_ARGUMENT -> 2; anything else (NOT_FOUND, ...) -> 1.
int report_status(const GlobalOptions& g, const std::string& what, const grpc::Status& status,
                  grpc::Channel* channel = nullptr);

std::string hex64(std::uint64_t v);
// "CODE: message".
std::string describe(const grpc::Status& status);
// Nearest-rank quantile of `v` (0 when empty).
double quantile(std::vector<double> v, double q);
// A finite number >= 0, or nullopt.
std::optional<double> parse_number(const std::string& text);
// A JSON string literal.
std::string json_string(const std::string& s);

// The commands; `args` are the words after the command name.
int cmd_create(const GlobalOptions& g, Args args);
int cmd_list(const GlobalOptions& g, Args args);
int cmd_info(const GlobalOptions& g, Args args);
int cmd_export(const GlobalOptions& g, Args args);
int cmd_delete(const GlobalOptions& g, Args args);
int cmd_replay(const GlobalOptions& g, Args args);
int cmd_watch(const GlobalOptions& g, Args args);

}  // namespace sculpt::cli
