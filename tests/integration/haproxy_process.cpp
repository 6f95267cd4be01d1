#include "integration/haproxy_process.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

namespace sculpt::integration {
namespace {

bool accepts(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return false;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const bool ok = connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  close(fd);
  return ok;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

int free_loopback_port() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = 0;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  int port = 0;
  if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0)
    port = ntohs(a.sin_port);
  close(fd);
  return port;
}

std::string haproxy_config(const std::string& template_text, int grpc_port, int http_port,
                           const std::vector<ReplicaPorts>& replicas) {
  static const std::regex server_line(R"(^(\s+)server\s+\S+\s+\S+?:(\d+)\s+id\s+\d+(.*)$)");
  static const std::regex check_port(R"(\bport\s+\d+)");
  std::istringstream in(template_text);
  std::ostringstream out;
  std::string line;
  bool servers_written = false;  // of the current backend
  while (std::getline(in, line)) {
    if (line.starts_with("backend ") || line.starts_with("frontend ")) servers_written = false;
    if (line == "    bind :50051 proto h2") {
      out << "    bind 127.0.0.1:" << grpc_port << " proto h2\n";
      continue;
    }
    if (line == "    bind :8080") {
      out << "    bind 127.0.0.1:" << http_port << "\n";
      continue;
    }
    std::smatch m;
    if (std::regex_match(line, m, server_line)) {
      if (servers_written) continue;
      servers_written = true;
      const bool grpc = m[2] == "50051";
      for (std::size_t k = 0; k < replicas.size(); ++k) {
        const std::string options = std::regex_replace(
            m[3].str(), check_port, "port " + std::to_string(replicas[k].http_port));
        out << m[1] << "server replica" << k + 1 << " 127.0.0.1:"
            << (grpc ? replicas[k].grpc_port : replicas[k].http_port) << " id " << k + 1 << options
            << "\n";
      }
      continue;
    }
    out << line << "\n";
  }
  return out.str();
}

std::string haproxy_template_path() { return std::string(SCULPT_SOURCE_DIR) + "/docker/haproxy.cfg"; }

HaproxyProcess::HaproxyProcess(std::vector<ReplicaPorts> replicas) : replicas_(std::move(replicas)) {
  char folder[] = "/tmp/sculpt-haproxy-XXXXXX";
  if (mkdtemp(folder)) folder_ = folder;
}

HaproxyProcess::~HaproxyProcess() {
  if (pid_ > 0) {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  std::error_code ec;
  if (!folder_.empty()) std::filesystem::remove_all(folder_, ec);
}

std::string HaproxyProcess::output() const { return read_file(folder_ + "/haproxy.log"); }

bool HaproxyProcess::start(std::string* error) {
  const auto fail = [&](const std::string& why) {
    if (error) *error = why + "\n--- haproxy ---\n" + output();
    return false;
  };
  if (folder_.empty()) return fail("no temp folder");
  const std::string text = read_file(haproxy_template_path());
  if (text.empty()) return fail("cannot read " + haproxy_template_path());
  grpc_port_ = free_loopback_port();
  http_port_ = free_loopback_port();
  const std::string config = folder_ + "/haproxy.cfg";
  std::ofstream(config) << haproxy_config(text, grpc_port_, http_port_, replicas_);
  const std::string log = folder_ + "/haproxy.log";
  pid_ = fork();
  if (pid_ < 0) return fail("fork failed");
  if (pid_ == 0) {
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
    }
    execlp("haproxy", "haproxy", "-db", "-f", config.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < deadline) {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return fail("haproxy exited (status " + std::to_string(status) + ")");
    }
    if (accepts(grpc_port_) && accepts(http_port_)) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return fail("haproxy did not listen within 10 s");
}

}  // namespace sculpt::integration
