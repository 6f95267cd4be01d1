#pragma once
// HAProxy (Debian's haproxy 2.6) in front of test replicas, as docker/haproxy.cfg puts it in
// front of the compose file's: the configuration is generated from that very file, so the
// tests exercise what is deployed and the two cannot drift. For every `server` line the file
// has, the first one of each backend is the pattern: it is repeated once per replica with the
// name r<k>, id <k>, the replica's loopback address (its gRPC port on `proto h2` lines, its
// HTTP port on the others; `check port` becomes its HTTP port), everything else as written.
// The frontends grpc and http bind free loopback ports; `timeout client/server/tunnel` may be
// shortened (HaproxyOptions::stream_timeout) to show what keeps idle streams open.
//
//   HaproxyOptions o;
//   o.replicas = {{a.grpc_port(), a.http_port()}, {b.grpc_port(), b.http_port()}};
//   HaproxyProcess proxy(o);
//   std::string error;
//   ASSERT_TRUE(proxy.start(&error)) << error;              // listening on both ports
//   auto client = client::SessionClient::connect(proxy.grpc_target());
//   ... http_get(proxy.http_port(), "/healthz") ...
//   proxy.stop();                                            // or the destructor
//
// Every wait is bounded; the child dies with the test process (PR_SET_PDEATHSIG) and the
// destructor kills it. Its output goes to a log file in its temp directory (log_text()).

#include <sys/types.h>

#include <chrono>
#include <optional>
#include <string>
#include <vector>

#include "support/temp_dir.h"

namespace sculpt::integration {

struct HaproxyReplica {
  int grpc_port = 0;
  int http_port = 0;
};

struct HaproxyOptions {
  std::vector<HaproxyReplica> replicas;  // server id k + 1 is replicas[k]
  // When set, `timeout client`, `timeout server` and `timeout tunnel` take this value.
  std::optional<std::chrono::milliseconds> stream_timeout;
  // How long start() waits for both ports to accept connections.
  std::chrono::milliseconds startup_timeout{10000};
};

// The haproxy binary (PATH lookup, /usr/sbin included); empty when it is not installed.
std::string haproxy_binary();
// docker/haproxy.cfg of the source tree.
std::string haproxy_template_path();

// The configuration for `options` from `template_text` (docker/haproxy.cfg) with the frontends
// on 127.0.0.1:grpc_port and 127.0.0.1:http_port. Empty with *error when the template lacks
// what the rewrite needs (the two frontends' bind lines, a server line per backend).
std::string haproxy_config(const std::string& template_text, const HaproxyOptions& options,
                           int grpc_port, int http_port, std::string* error);

class HaproxyProcess {
 public:
  explicit HaproxyProcess(HaproxyOptions options);
  // stop().
  ~HaproxyProcess();
  HaproxyProcess(const HaproxyProcess&) = delete;
  HaproxyProcess& operator=(const HaproxyProcess&) = delete;

  // Picks two free loopback ports, writes the configuration, starts `haproxy -db -f CFG` and
  // waits (startup_timeout) until both ports accept connections. False with a message (the
  // configuration check's or the log's) otherwise.
  bool start(std::string* error);
  // SIGTERM, then SIGKILL after 5 s; reaps. Idempotent.
  void stop();

  bool running() const { return pid_ > 0; }
  int grpc_port() const { return grpc_port_; }
  int http_port() const { return http_port_; }
  std::string grpc_target() const { return "127.0.0.1:" + std::to_string(grpc_port_); }
  // The configuration it runs with, and what it wrote.
  const std::string& config() const { return config_; }
  std::string log_text() const;

 private:
  HaproxyOptions options_;
  test::TempDir dir_{"sculpt-haproxy"};
  pid_t pid_ = -1;
  int grpc_port_ = 0;
  int http_port_ = 0;
  std::string config_;
};

}  // namespace sculpt::integration
