#include "integration/haproxy_process.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "support/ports.h"

#ifndef SCULPT_HAPROXY_CONFIG
#error "SCULPT_HAPROXY_CONFIG must name docker/haproxy.cfg"
#endif

namespace sculpt::integration {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

namespace {

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

std::vector<std::string> split_words(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> words;
  for (std::string w; in >> w;) words.push_back(w);
  return words;
}

std::string join_words(const std::vector<std::string>& words) {
  std::string out = "  ";
  for (std::size_t i = 0; i < words.size(); ++i) out += (i ? " " : "") + words[i];
  return out;
}

bool accepts(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  const bool ok = connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  close(fd);
  return ok;
}

// Waits up to `bound` for `pid` to exit (reaping it); false when it still runs.
bool reap(pid_t pid, milliseconds bound) {
  const auto deadline = Clock::now() + bound;
  for (;;) {
    int status = 0;
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid || (r < 0 && errno != EINTR)) return true;
    if (Clock::now() >= deadline) return false;
    std::this_thread::sleep_for(milliseconds(5));
  }
}

// fork + execv with stdin on /dev/null and stdout and stderr appended to `log_path`.
pid_t spawn_logged(const std::vector<std::string>& args, const std::string& log_path) {
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const int devnull = open("/dev/null", O_RDONLY | O_CLOEXEC);
  const int log = open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0600);
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid == 0) {
    // child: async-signal-safe calls only until execv
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != parent) _exit(127);
    if (devnull >= 0) dup2(devnull, 0);
    if (log >= 0) {
      dup2(log, 1);
      dup2(log, 2);
    }
    execv(argv[0], argv.data());
    _exit(127);
  }
  if (devnull >= 0) close(devnull);
  if (log >= 0) close(log);
  return pid;
}

}  // namespace

std::string haproxy_binary() {
  for (const char* dir : {"/usr/sbin", "/usr/local/sbin", "/usr/bin", "/usr/local/bin"}) {
    const std::string path = std::string(dir) + "/haproxy";
    if (access(path.c_str(), X_OK) == 0) return path;
  }
  return {};
}

std::string haproxy_template_path() { return SCULPT_HAPROXY_CONFIG; }

std::string haproxy_config(const std::string& template_text, const HaproxyOptions& options,
                           int grpc_port, int http_port, std::string* error) {
  const auto fail = [&](const std::string& why) {
    if (error) *error = "docker/haproxy.cfg: " + why;
    return std::string();
  };
  std::istringstream in(template_text);
  std::ostringstream out;
  std::string section, name;  // "frontend" / "backend" / ..., and its name
  bool server_done = false;   // this backend's server lines are written
  int binds = 0, backends_with_servers = 0, backends = 0;
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> words = split_words(line);
    if (words.empty() || words[0][0] == '#') {
      out << line << '\n';
      continue;
    }
    if (line[0] != ' ' && line[0] != '\t') {
      section = words[0];
      name = words.size() > 1 ? words[1] : "";
      server_done = false;
      if (section == "backend") ++backends;
      out << line << '\n';
      continue;
    }
    if (section == "frontend" && words[0] == "bind" && words.size() > 1) {
      if (name != "grpc" && name != "http") return fail("unknown frontend " + name);
      words[1] = "127.0.0.1:" + std::to_string(name == "grpc" ? grpc_port : http_port);
      out << join_words(words) << '\n';
      ++binds;
      continue;
    }
    if (section == "defaults" && words[0] == "timeout" && words.size() == 3 &&
        options.stream_timeout &&
        (words[1] == "client" || words[1] == "server" || words[1] == "tunnel")) {
      words[2] = std::to_string(options.stream_timeout->count()) + "ms";
      out << join_words(words) << '\n';
      continue;
    }
    if (section == "backend" && words[0] == "server") {
      if (server_done) continue;  // the pattern line stands for all of them
      server_done = true;
      ++backends_with_servers;
      if (words.size() < 3) return fail("a server line without an address: " + line);
      const bool grpc = line.find("proto h2") != std::string::npos;
      for (std::size_t k = 0; k < options.replicas.size(); ++k) {
        std::vector<std::string> server = words;
        const HaproxyReplica& r = options.replicas[k];
        server[1] = std::to_string(k + 1);
        server[1].insert(server[1].begin(), 'r');  // note: "r" + ... trips g++ 12's -Wrestrict
        server[2] = "127.0.0.1:" + std::to_string(grpc ? r.grpc_port : r.http_port);
        for (std::size_t i = 3; i + 1 < server.size(); ++i) {
          if (server[i] == "id") server[i + 1] = std::to_string(k + 1);
          if (server[i] == "port" && server[i - 1] == "check")
            server[i + 1] = std::to_string(r.http_port);
        }
        out << join_words(server) << '\n';
      }
      continue;
    }
    out << line << '\n';
  }
  if (binds != 2) return fail("expected the bind lines of frontends grpc and http");
  if (backends == 0 || backends_with_servers != backends)
    return fail("every backend needs a server line");
  return out.str();
}

HaproxyProcess::HaproxyProcess(HaproxyOptions options) : options_(std::move(options)) {}

HaproxyProcess::~HaproxyProcess() { stop(); }

bool HaproxyProcess::start(std::string* error) {
  const auto fail = [&](const std::string& why) {
    if (error) *error = why + "\n--- haproxy log ---\n" + log_text() + "--- config ---\n" + config_;
    stop();
    return false;
  };
  if (running()) return fail("already running");
  const std::string binary = haproxy_binary();
  if (binary.empty()) return fail("haproxy is not installed (scripts/install-deps.sh)");
  const std::string template_text = read_file(haproxy_template_path());
  if (template_text.empty()) return fail("cannot read " + haproxy_template_path());
  grpc_port_ = test::free_loopback_port();
  http_port_ = test::free_loopback_port();
  std::string why;
  config_ = haproxy_config(template_text, options_, grpc_port_, http_port_, &why);
  if (config_.empty()) return fail(why);
  const std::string config_path = dir_.file("haproxy.cfg");
  {
    std::ofstream f(config_path);
    f << config_;
    if (!f) return fail("cannot write " + config_path);
  }
  // note: -db keeps it in the foreground (no daemon, no master): the pid is haproxy itself
  pid_ = spawn_logged({binary, "-db", "-f", config_path}, dir_.file("haproxy.log"));
  if (pid_ < 0) return fail(std::string("fork: ") + std::strerror(errno));
  const auto deadline = Clock::now() + options_.startup_timeout;
  while (!(accepts(grpc_port_) && accepts(http_port_))) {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return fail("haproxy exited before it listened (status " + std::to_string(status) + ")");
    }
    if (Clock::now() >= deadline)
      return fail("haproxy did not listen on both ports within " +
                  std::to_string(options_.startup_timeout.count()) + " ms");
    std::this_thread::sleep_for(milliseconds(20));
  }
  return true;
}

void HaproxyProcess::stop() {
  if (!running()) return;
  ::kill(pid_, SIGTERM);
  if (!reap(pid_, std::chrono::seconds(5))) {
    ::kill(pid_, SIGKILL);
    reap(pid_, std::chrono::seconds(30));
  }
  pid_ = -1;
}

std::string HaproxyProcess::log_text() const { return read_file(dir_.file("haproxy.log")); }

}  // namespace sculpt::integration
