#include "integration/server_process.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace sculpt::integration {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

#ifndef SCULPT_SERVER_BINARY
#error "SCULPT_SERVER_BINARY must name the sculpt-server binary"
#endif

std::string server_binary() { return SCULPT_SERVER_BINARY; }

std::map<std::string, std::string> parse_logfmt(const std::string& line) {
  std::map<std::string, std::string> fields;
  std::size_t i = 0;
  const std::size_t n = line.size();
  while (i < n) {
    while (i < n && line[i] == ' ') ++i;
    const std::size_t key_begin = i;
    while (i < n && line[i] != '=' && line[i] != ' ') ++i;
    if (i >= n || line[i] != '=') {
      // a bare word: not a field
      continue;
    }
    std::string key = line.substr(key_begin, i - key_begin);
    ++i;  // '='
    std::string value;
    if (i < n && line[i] == '"') {
      ++i;
      while (i < n && line[i] != '"') {
        if (line[i] == '\\' && i + 1 < n) {
          const char e = line[i + 1];
          value += e == 'n' ? '\n' : e == 't' ? '\t' : e == 'r' ? '\r' : e;
          i += 2;
        } else {
          value += line[i++];
        }
      }
      ++i;  // closing quote
    } else {
      const std::size_t v = i;
      while (i < n && line[i] != ' ') ++i;
      value = line.substr(v, i - v);
    }
    if (!key.empty()) fields[key] = value;
  }
  return fields;
}

std::string ExitStatus::describe() const {
  if (timed_out) return "did not exit within the bound (killed)";
  if (exited) return "exited with status " + std::to_string(code);
  if (signal != 0)
    return std::string("killed by signal ") + std::to_string(signal) + " (" + strsignal(signal) +
           ")";
  return "unknown";
}

namespace {

ExitStatus decode_wait_status(int status) {
  ExitStatus s;
  if (WIFEXITED(status)) {
    s.exited = true;
    s.code = WEXITSTATUS(status);
  } else if (WIFSIGNALED(status)) {
    s.signal = WTERMSIG(status);
  }
  return s;
}

// Waits up to `bound` for `pid` to exit; nullopt when it is still running.
std::optional<ExitStatus> wait_pid(pid_t pid, milliseconds bound) {
  const auto deadline = Clock::now() + bound;
  for (;;) {
    int status = 0;
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) return decode_wait_status(status);
    if (r < 0 && errno != EINTR) {
      ExitStatus s;  // already reaped or not our child
      return s;
    }
    if (Clock::now() >= deadline) return std::nullopt;
    std::this_thread::sleep_for(milliseconds(5));
  }
}

struct Spawned {
  pid_t pid = -1;
  int out_fd = -1;
  int err_fd = -1;
  std::string error;
};

// fork + execv with stdout and stderr on pipes and stdin on /dev/null.
Spawned spawn(const std::vector<std::string>& args) {
  Spawned s;
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  int out_pipe[2], err_pipe[2];
  if (pipe2(out_pipe, O_CLOEXEC) != 0) {
    s.error = std::string("pipe2: ") + std::strerror(errno);
    return s;
  }
  if (pipe2(err_pipe, O_CLOEXEC) != 0) {
    s.error = std::string("pipe2: ") + std::strerror(errno);
    close(out_pipe[0]);
    close(out_pipe[1]);
    return s;
  }
  const int devnull = open("/dev/null", O_RDONLY | O_CLOEXEC);
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid == 0) {
    // child: async-signal-safe calls only until execv
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != parent) _exit(127);
    if (devnull >= 0) dup2(devnull, 0);
    dup2(out_pipe[1], 1);
    dup2(err_pipe[1], 2);
    execv(argv[0], argv.data());
    const char msg[] = "execv failed\n";
    [[maybe_unused]] const ssize_t w = write(2, msg, sizeof(msg) - 1);
    _exit(127);
  }
  if (devnull >= 0) close(devnull);
  close(out_pipe[1]);
  close(err_pipe[1]);
  if (pid < 0) {
    s.error = std::string("fork: ") + std::strerror(errno);
    close(out_pipe[0]);
    close(err_pipe[0]);
    return s;
  }
  s.pid = pid;
  s.out_fd = out_pipe[0];
  s.err_fd = err_pipe[0];
  return s;
}

}  // namespace

// One pipe read line by line on a thread until EOF (or stop).
struct ServerProcess::Reader {
  int fd = -1;
  std::string prefix;
  std::atomic<bool> stop{false};
  std::thread thread;

  ~Reader() {
    stop = true;
    if (thread.joinable()) thread.join();
    if (fd >= 0) close(fd);
  }
};

ServerProcess::ServerProcess(ServerOptions options) : options_(std::move(options)) {
  const char* tmp = std::getenv("TMPDIR");
  std::string pattern = std::string(tmp && *tmp ? tmp : "/tmp") + "/sculpt-it-XXXXXX";
  std::vector<char> buf(pattern.begin(), pattern.end());
  buf.push_back('\0');
  if (mkdtemp(buf.data()) != nullptr) data_dir_ = buf.data();
}

ServerProcess::~ServerProcess() {
  if (running()) kill9();
  stop_readers();
  if (!data_dir_.empty() && std::getenv("SCULPT_KEEP_TEST_DATA") == nullptr) {
    std::error_code ec;
    std::filesystem::remove_all(data_dir_, ec);
  }
}

void ServerProcess::stop_readers() {
  for (auto& r : readers_) {
    // note: readers end at EOF once the child is gone; the stop flag bounds it otherwise
    r->stop = true;
  }
  readers_.clear();
}

bool ServerProcess::start(std::string* error) {
  const auto fail = [&](const std::string& why) {
    if (error) *error = why + "\n--- server log ---\n" + log_text();
    return false;
  };
  if (running()) return fail("already running");
  if (data_dir_.empty()) return fail("could not make a temporary data directory");
  stop_readers();
  std::vector<std::string> args = {server_binary(),
                                   "serve",
                                   "--bind",
                                   "127.0.0.1",
                                   "--grpc-port",
                                   "0",
                                   "--http-port",
                                   "0",
                                   options_.store.empty() ? "--data-dir" : "--store",
                                   options_.store.empty() ? data_dir_ : options_.store,
                                   "--tick-hz",
                                   std::to_string(options_.tick_hz)};
  args.insert(args.end(), options_.extra_args.begin(), options_.extra_args.end());
  std::size_t first_line;
  {
    std::lock_guard<std::mutex> lock(log_mutex_);
    std::string cmd;
    for (const std::string& a : args) cmd += (cmd.empty() ? "" : " ") + a;
    lines_.push_back("---- run " + std::to_string(++runs_) + ": " + cmd);
    first_line = lines_.size();
  }
  Spawned s = spawn(args);
  if (s.pid < 0) return fail(s.error);
  pid_ = s.pid;
  grpc_port_ = http_port_ = 0;
  for (const auto& [fd, prefix] :
       {std::pair{s.err_fd, std::string()}, std::pair{s.out_fd, std::string("[stdout] ")}}) {
    auto r = std::make_unique<Reader>();
    r->fd = fd;
    r->prefix = prefix;
    Reader* raw = r.get();
    r->thread = std::thread([this, raw] {
      std::string partial;
      char buf[4096];
      for (;;) {
        pollfd p{raw->fd, POLLIN, 0};
        const int pr = poll(&p, 1, 100);
        if (pr < 0 && errno == EINTR) continue;
        if (pr == 0) {
          if (raw->stop) break;
          continue;
        }
        const ssize_t n = read(raw->fd, buf, sizeof(buf));
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
        partial.append(buf, static_cast<std::size_t>(n));
        std::size_t nl;
        bool any = false;
        std::lock_guard<std::mutex> lock(log_mutex_);
        while ((nl = partial.find('\n')) != std::string::npos) {
          lines_.push_back(raw->prefix + partial.substr(0, nl));
          partial.erase(0, nl + 1);
          any = true;
        }
        if (any) log_cv_.notify_all();
      }
      std::lock_guard<std::mutex> lock(log_mutex_);
      if (!partial.empty()) lines_.push_back(raw->prefix + partial);
      log_cv_.notify_all();
    });
    readers_.push_back(std::move(r));
  }

  // wait for the listening line, or the child's exit, or the bound
  const auto deadline = Clock::now() + options_.startup_timeout;
  std::size_t scanned = first_line;
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(log_mutex_);
      log_cv_.wait_for(lock, milliseconds(50), [&] { return lines_.size() > scanned; });
      for (; scanned < lines_.size(); ++scanned) {
        const std::string& line = lines_[scanned];
        if (line.rfind("[stdout] ", 0) == 0) continue;
        const auto fields = parse_logfmt(line);
        const auto msg = fields.find("msg");
        if (msg == fields.end() || msg->second != "listening") continue;
        const auto port_of = [&](const char* key) {
          const auto f = fields.find(key);
          if (f == fields.end()) return 0;
          const std::size_t colon = f->second.rfind(':');
          if (colon == std::string::npos) return 0;
          return std::atoi(f->second.c_str() + colon + 1);
        };
        grpc_port_ = port_of("grpc");
        http_port_ = port_of("http");
        if (grpc_port_ <= 0 || http_port_ <= 0) {
          lock.unlock();
          return fail("listening line without grpc=HOST:PORT and http=HOST:PORT: " + line);
        }
        return true;
      }
    }
    if (const auto exited = wait_pid(pid_, milliseconds(0))) {
      pid_ = -1;
      std::this_thread::sleep_for(milliseconds(100));  // let the readers catch the last lines
      return fail("sculpt-server " + exited->describe() + " before msg=listening");
    }
    if (Clock::now() >= deadline) {
      kill9();
      return fail("no msg=listening line within " +
                  std::to_string(options_.startup_timeout.count()) + " ms");
    }
  }
}

ExitStatus ServerProcess::wait_exit(milliseconds bound) {
  if (!running()) return ExitStatus{};
  if (auto s = wait_pid(pid_, bound)) {
    pid_ = -1;
    return *s;
  }
  ::kill(pid_, SIGKILL);
  ExitStatus s = wait_pid(pid_, std::chrono::seconds(30)).value_or(ExitStatus{});
  s.timed_out = true;
  pid_ = -1;
  return s;
}

ExitStatus ServerProcess::terminate(milliseconds bound) {
  if (!running()) return ExitStatus{};
  ::kill(pid_, SIGTERM);
  return wait_exit(bound);
}

ExitStatus ServerProcess::kill9() {
  if (!running()) return ExitStatus{};
  ::kill(pid_, SIGKILL);
  ExitStatus s = wait_pid(pid_, std::chrono::seconds(30)).value_or(ExitStatus{});
  pid_ = -1;
  return s;
}

bool ServerProcess::restart(std::string* error) {
  if (running()) kill9();
  return start(error);
}

std::vector<std::string> ServerProcess::log_lines() const {
  std::lock_guard<std::mutex> lock(log_mutex_);
  return lines_;
}

std::string ServerProcess::log_text() const {
  std::lock_guard<std::mutex> lock(log_mutex_);
  std::string text;
  for (const std::string& l : lines_) text += l + "\n";
  return text;
}

std::optional<std::string> ServerProcess::wait_for_log(
    const std::map<std::string, std::string>& fields, milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  std::unique_lock<std::mutex> lock(log_mutex_);
  std::size_t scanned = 0;
  for (;;) {
    for (; scanned < lines_.size(); ++scanned) {
      const auto f = parse_logfmt(lines_[scanned]);
      bool all = true;
      for (const auto& [k, v] : fields) {
        const auto it = f.find(k);
        if (it == f.end() || it->second != v) {
          all = false;
          break;
        }
      }
      if (all) return lines_[scanned];
    }
    if (log_cv_.wait_until(lock, deadline) == std::cv_status::timeout && scanned == lines_.size()) {
      return std::nullopt;
    }
  }
}

std::uint64_t ServerProcess::rss_bytes() const {
  if (!running()) return 0;
  std::ifstream in("/proc/" + std::to_string(pid_) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) {
      std::istringstream is(line.substr(6));
      std::uint64_t kb = 0;
      is >> kb;
      return kb * 1024;
    }
  }
  return 0;
}

ProcessResult run_process(const std::vector<std::string>& argv, milliseconds bound) {
  ProcessResult result;
  Spawned s = spawn(argv);
  if (s.pid < 0) {
    result.err = s.error;
    return result;
  }
  const auto deadline = Clock::now() + bound;
  bool out_open = true, err_open = true, killed = false;
  char buf[8192];
  while (out_open || err_open) {
    pollfd p[2] = {{s.out_fd, static_cast<short>(out_open ? POLLIN : 0), 0},
                   {s.err_fd, static_cast<short>(err_open ? POLLIN : 0), 0}};
    const auto left = std::chrono::duration_cast<milliseconds>(deadline - Clock::now()).count();
    if (left <= 0) {
      ::kill(s.pid, SIGKILL);
      killed = true;
      break;
    }
    const int pr = poll(p, 2, static_cast<int>(std::min<long long>(left, 100)));
    if (pr < 0 && errno != EINTR) break;
    for (int k = 0; k < 2; ++k) {
      if (!(p[k].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      const ssize_t n = read(p[k].fd, buf, sizeof(buf));
      if (n > 0) {
        (k == 0 ? result.out : result.err).append(buf, static_cast<std::size_t>(n));
      } else if (n == 0 || errno != EINTR) {
        (k == 0 ? out_open : err_open) = false;
      }
    }
  }
  close(s.out_fd);
  close(s.err_fd);
  std::optional<ExitStatus> exited = wait_pid(s.pid, std::chrono::seconds(30));
  if (!exited) {
    ::kill(s.pid, SIGKILL);
    killed = true;
    exited = wait_pid(s.pid, std::chrono::seconds(30));
  }
  result.status = exited.value_or(ExitStatus{});
  result.status.timed_out = killed;
  return result;
}

}  // namespace sculpt::integration
