#pragma once
// HAProxy (Debian's `haproxy`) in front of a test's replicas, from docker/haproxy.cfg itself
// (haproxy_config() fills in the addresses), so the tests run the routing the deployment
// runs. Started on free loopback ports with `haproxy -W -db -f FILE` as the test's child
// (PR_SET_PDEATHSIG: it dies with the test); every wait is bounded.

#include <sys/types.h>

#include <chrono>
#include <string>
#include <vector>

namespace sculpt::integration {

struct ReplicaPorts {
  int grpc_port = 0;
  int http_port = 0;
};

// docker/haproxy.cfg's text with its `bind :50051` and `bind :8080` lines on 127.0.0.1 at
// `grpc_port` and `http_port`, and each backend's server lines made from its first one, one
// per replica: name replicaK, address 127.0.0.1 and the replica's gRPC port (a backend of
// the gRPC port 50051) or HTTP port (8080), `id K` and the health check's `port`.
std::string haproxy_config(const std::string& template_text, int grpc_port, int http_port,
                           const std::vector<ReplicaPorts>& replicas);

// The repository's docker/haproxy.cfg (SCULPT_SOURCE_DIR).
std::string haproxy_template_path();

class HaproxyProcess {
 public:
  explicit HaproxyProcess(std::vector<ReplicaPorts> replicas);
  ~HaproxyProcess();  // SIGKILL and reap; the config folder removed
  HaproxyProcess(const HaproxyProcess&) = delete;
  HaproxyProcess& operator=(const HaproxyProcess&) = delete;

  // Writes the config (free ports for both frontends), runs haproxy, waits (bounded) until
  // both frontends accept connections. False with haproxy's output in *error on failure.
  bool start(std::string* error);
  int grpc_port() const { return grpc_port_; }
  int http_port() const { return http_port_; }
  std::string grpc_target() const { return "127.0.0.1:" + std::to_string(grpc_port_); }
  std::string output() const;  // what haproxy printed (for failure messages)

 private:
  std::vector<ReplicaPorts> replicas_;
  std::string folder_;
  pid_t pid_ = -1;
  int grpc_port_ = 0, http_port_ = 0;
};

// A port that was free on 127.0.0.1 a moment ago (bind to port 0, read it, close).
int free_loopback_port();

}  // namespace sculpt::integration
