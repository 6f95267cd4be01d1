#pragma once
// The real `sculpt-server serve` as a child process of an integration test: a fresh data
// directory, loopback ports chosen by the server (--grpc-port 0 --http-port 0) and read back
// from its `msg=listening` log line, its stderr kept line by line for failure messages.
//
// Every wait here is bounded. The destructor SIGKILLs a child that is still running and
// reaps it, and the child is started with PR_SET_PDEATHSIG so that it dies with the test
// process too: no test leaves a server behind.

#include <sys/types.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace sculpt::integration {

// The path of the sculpt-server binary under test (SCULPT_SERVER_BINARY).
std::string server_binary();

// The `key=value` fields of one logfmt line (quoted values unescaped); empty on a line that
// is not logfmt.
std::map<std::string, std::string> parse_logfmt(const std::string& line);

// How the child exited: `exited` with `code`, or killed by `signal`; `timed_out` when it did
// not exit within the bound (it is then still running).
struct ExitStatus {
  bool exited = false;
  int code = -1;
  int signal = 0;
  bool timed_out = false;
  std::string describe() const;
};

struct ServerOptions {
  // Flags appended after the harness's own
  // (`serve --bind 127.0.0.1 --grpc-port 0 --http-port 0 --data-dir DIR --tick-hz N`).
  std::vector<std::string> extra_args;
  // Non-empty: `--store STORE` instead of `--data-dir DIR` (a database replicas share).
  std::string store;
  int tick_hz = 60;
  // How long to wait for `msg=listening`.
  std::chrono::milliseconds startup_timeout{30000};
};

class ServerProcess {
 public:
  // Makes a fresh data directory (mkdtemp under $TMPDIR or /tmp); does not start the server.
  explicit ServerProcess(ServerOptions options = {});
  // Kills (SIGKILL) and reaps a running child, stops the log readers, removes the data
  // directory (kept when SCULPT_KEEP_TEST_DATA is set in the environment).
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // Spawns the server and waits (bounded by startup_timeout) for its listening line. False
  // with a message (including the log so far) when it exits first, times out, or the line
  // lacks grpc=HOST:PORT / http=HOST:PORT.
  bool start(std::string* error);
  // SIGTERM, then waits up to `bound` for the exit; SIGKILLs it when the bound passes
  // (timed_out is then set in the result).
  ExitStatus terminate(std::chrono::milliseconds bound = std::chrono::seconds(15));
  // SIGKILL and reap.
  ExitStatus kill9();
  // kill9() if running, then start() again on the same data directory (new ports).
  bool restart(std::string* error);

  bool running() const { return pid_ > 0; }
  pid_t pid() const { return pid_; }
  int grpc_port() const { return grpc_port_; }
  int http_port() const { return http_port_; }
  std::string grpc_target() const { return "127.0.0.1:" + std::to_string(grpc_port_); }
  const std::string& data_dir() const { return data_dir_; }

  // Every line the server wrote so far, over all its runs (runs separated by a marker line);
  // stdout lines are prefixed "[stdout] ".
  std::vector<std::string> log_lines() const;
  std::string log_text() const;
  // Waits up to `timeout` for a stderr line whose logfmt fields include every given
  // (key, value); returns the line.
  std::optional<std::string> wait_for_log(const std::map<std::string, std::string>& fields,
                                          std::chrono::milliseconds timeout);

  // The child's resident set size from /proc/PID/status, bytes (0 when unknown).
  std::uint64_t rss_bytes() const;

 private:
  struct Reader;
  void stop_readers();
  ExitStatus wait_exit(std::chrono::milliseconds bound);

  ServerOptions options_;
  std::string data_dir_;
  pid_t pid_ = -1;
  int grpc_port_ = 0;
  int http_port_ = 0;
  int runs_ = 0;

  mutable std::mutex log_mutex_;
  std::condition_variable log_cv_;
  std::vector<std::string> lines_;
  std::vector<std::unique_ptr<Reader>> readers_;
};

// A finished child process: exit status and what it wrote.
struct ProcessResult {
  ExitStatus status;
  std::string out;
  std::string err;
};

// Runs `argv` (argv[0] is the path) to completion, waiting at most `bound`; SIGKILLs it when
// the bound passes (status.timed_out then set).
ProcessResult run_process(const std::vector<std::string>& argv,
                          std::chrono::milliseconds bound = std::chrono::seconds(60));

}  // namespace sculpt::integration
