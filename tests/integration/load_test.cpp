// The load generator as an operator runs it: the real `sculpt-load` binary against the real
// server on loopback. These tests check behaviour (no errors, no replica mismatches, the
// counts add up, the exit statuses, a repeatable seed), never speed: every latency bound
// they pass is either impossible on purpose or generous.

#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fstream>
#include <sstream>

#include "integration/support.h"

namespace sculpt::integration {
namespace {

namespace pb = google::protobuf;

// <build>/server/sculpt-server -> <build>/client/sculpt-load
std::string load_binary() {
  std::string path = server_binary();
  const std::string suffix = "server/sculpt-server";
  if (path.size() >= suffix.size() &&
      path.compare(path.size() - suffix.size(), suffix.size(), suffix) == 0) {
    path.replace(path.size() - suffix.size(), suffix.size(), "client/sculpt-load");
  }
  return path;
}

// A loopback port nothing listens on: bound once by the kernel's choice, then closed.
int closed_port() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t len = sizeof(addr);
  if (fd < 0 || bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    if (fd >= 0) close(fd);
    return 1;  // reserved, never listening
  }
  const int port = ntohs(addr.sin_port);
  close(fd);
  return port;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The JSON report, parsed into a Struct (which also proves it is valid JSON).
struct JsonReport {
  pb::Struct root;
  std::string text;

  // The value at a dotted path ("totals.errors"); null when absent.
  const pb::Value* at(const std::string& path) const {
    const pb::Struct* s = &root;
    const pb::Value* v = nullptr;
    std::stringstream parts(path);
    for (std::string part; std::getline(parts, part, '.');) {
      if (!s) return nullptr;
      const auto it = s->fields().find(part);
      if (it == s->fields().end()) return nullptr;
      v = &it->second;
      s = v->has_struct_value() ? &v->struct_value() : nullptr;
    }
    return v;
  }
  double number(const std::string& path) const {
    const pb::Value* v = at(path);
    return v && v->kind_case() == pb::Value::kNumberValue ? v->number_value() : -1.0;
  }
};

::testing::AssertionResult parse_report(const std::string& path, JsonReport* out) {
  out->text = read_file(path);
  if (out->text.empty()) return ::testing::AssertionFailure() << "no JSON report at " << path;
  const auto status = pb::util::JsonStringToMessage(out->text, &out->root);
  if (!status.ok()) {
    return ::testing::AssertionFailure()
           << "the report is not valid JSON: " << status.ToString() << "\n"
           << out->text;
  }
  return ::testing::AssertionSuccess();
}

// The light scene of the runs below (see ShortRun...).
constexpr const char* kBase = "icosphere:3";
constexpr const char* kDetail = "0.4-0.6";
// Backstop of one sculpt-load run: its own --drain-timeout bounds it well before.
constexpr milliseconds kRunBound{300000};

class Load : public ServerTest {
 protected:
  void SetUp() override {
    ASSERT_EQ(access(load_binary().c_str(), X_OK), 0)
        << load_binary() << " is missing: build the sculpt-load target";
  }

  // Runs sculpt-load with these flags (bounded), printing its output when a test fails.
  ProcessResult run_load(std::vector<std::string> flags,
                         milliseconds bound = milliseconds(120000)) {
    flags.insert(flags.begin(), load_binary());
    ProcessResult r = run_process(flags, bound);
    last_ = r.out + "\n--- stderr ---\n" + r.err;
    return r;
  }
  void TearDown() override {
    if (HasFailure()) std::cerr << "--- sculpt-load stdout ---\n" << last_ << "\n";
    ServerTest::TearDown();
  }
  std::string json_path(const std::string& name) const {
    return server_->data_dir() + "/" + name + ".json";
  }

  std::string last_;
};

TEST_F(Load, ShortRunOfSeveralClientsHasNoErrorsAndNoMismatches) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string json = json_path("short");
  // note: --pause-ms 0 makes the dab count exact: 30/s for 3 s is 90 slots per client. A
  // coarse detail on icosphere:3 keeps the engine's work small enough for the sanitizer
  // builds, and a long drain lets a slow build catch up (behaviour, not speed)
  const ProcessResult r = run_load({"--server",        server_->grpc_target(),
                                    "--clients",       "4",
                                    "--sessions",      "2",
                                    "--rate",          "30",
                                    "--duration",      "3",
                                    "--pause-ms",      "0",
                                    "--seed",          "7",
                                    "--base",          kBase,
                                    "--detail",        kDetail,
                                    "--drain-timeout", "120",
                                    "--json",          json,
                                    "--server-pid",    std::to_string(server_->pid()),
                                    "--quiet"},
                                   kRunBound);
  ASSERT_TRUE(r.status.exited) << r.status.describe();
  EXPECT_EQ(r.status.code, 0) << r.out << r.err;
  JsonReport rep;
  ASSERT_TRUE(parse_report(json, &rep));

  EXPECT_EQ(rep.number("totals.errors"), 0) << rep.text;
  EXPECT_EQ(rep.number("totals.mismatches"), 0);
  EXPECT_EQ(rep.number("totals.mirrors_checked"), 4) << "every client keeps a replica by default";
  EXPECT_EQ(rep.number("totals.clients_connected"), 4);
  const double sent = rep.number("totals.dabs_sent");
  EXPECT_GE(sent, 0.9 * 360) << "4 clients x 30 dabs/s x 3 s";
  EXPECT_LE(sent, 360);
  EXPECT_EQ(rep.number("totals.dabs_confirmed"), sent) << "every dab named by a delta";
  EXPECT_EQ(rep.number("totals.event_errors"), 0);
  EXPECT_GE(rep.number("totals.acks"), sent) << "dabs plus begins and ends are acked";
  EXPECT_EQ(rep.number("latency_ms.count"), sent);
  EXPECT_GT(rep.number("latency_ms.p50"), 0);
  EXPECT_LE(rep.number("latency_ms.p50"), rep.number("latency_ms.p99"));
  EXPECT_LE(rep.number("latency_ms.p99"), rep.number("latency_ms.max"));
  EXPECT_GT(rep.number("rates.dabs_per_s"), 0);
  EXPECT_GT(rep.number("rates.deltas_per_s"), 0);
  EXPECT_GT(rep.number("totals.bytes_in"), rep.number("totals.bytes_out"))
      << "deltas carry meshes, dabs are small";
  EXPECT_GE(rep.number("rates.server_cpu_cores"), 0) << "--server-pid gives the server's CPU";
  EXPECT_EQ(rep.at("result.ok")->bool_value(), true);
  // two sessions of two clients each, both sculpted and checked
  const pb::Value* sessions = rep.at("sessions");
  ASSERT_NE(sessions, nullptr);
  ASSERT_EQ(sessions->list_value().values_size(), 2);
  for (const pb::Value& s : sessions->list_value().values()) {
    const auto& f = s.struct_value().fields();
    EXPECT_EQ(f.at("clients").number_value(), 2);
    EXPECT_EQ(f.at("mirrors_checked").number_value(), 2);
    EXPECT_GT(f.at("seq").number_value(), 0);
    // the server agrees about the events it applied (asked by the operator: the keys of
    // these sessions are sculpt-load's)
    const auto info = operator_->get_session(f.at("id").string_value());
    ASSERT_TRUE(info.ok()) << describe(info.status);
    EXPECT_EQ(static_cast<double>(info.value.seq()), f.at("seq").number_value());
  }
  // the human table on stdout
  EXPECT_NE(r.out.find("replica mismatches      0"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("result                  OK"), std::string::npos) << r.out;
}

TEST_F(Load, SameSeedSculptsTheSameMesh) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  // one client: the session applies exactly the events it sends, in order, so the mesh
  // depends only on the strokes the seed chose
  const auto fingerprint = [&](const std::string& seed, const std::string& name) -> std::uint64_t {
    const std::string json = json_path(name);
    const ProcessResult r = run_load({"--server",        server_->grpc_target(),
                                      "--base",          kBase,
                                      "--detail",        kDetail,
                                      "--dabs",          "60",
                                      "--rate",          "200",
                                      "--stroke-dabs",   "20-30",
                                      "--pause-ms",      "0",
                                      "--seed",          seed,
                                      "--drain-timeout", "120",
                                      "--json",          json,
                                      "--quiet"},
                                     kRunBound);
    EXPECT_TRUE(r.status.exited && r.status.code == 0) << r.status.describe() << r.out << r.err;
    JsonReport rep;
    EXPECT_TRUE(parse_report(json, &rep));
    EXPECT_EQ(rep.number("totals.dabs_sent"), 60);
    const pb::Value* sessions = rep.at("sessions");
    if (!sessions || sessions->list_value().values_size() != 1) {
      ADD_FAILURE() << "no session in the report";
      return 0;
    }
    const std::string id =
        sessions->list_value().values(0).struct_value().fields().at("id").string_value();
    return operator_->get_session(id).value.mesh_fingerprint();
  };
  const std::uint64_t a = fingerprint("11", "a"), b = fingerprint("11", "b"),
                      c = fingerprint("12", "c");
  EXPECT_EQ(hex64(a), hex64(b)) << "the same seed must send the same strokes";
  EXPECT_NE(hex64(a), hex64(c)) << "another seed must send other strokes";
}

// --replica first and --mirror first (the flag's old name) choose the same clients: one
// replica per session is checked; only the old name prints a deprecation warning.
TEST_F(Load, ReplicaFlagAndItsOldNameMirrorChooseTheSameClients) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  for (const std::string flag : {"--replica", "--mirror"}) {
    SCOPED_TRACE(flag);
    const std::string json = json_path(flag.substr(2));
    const ProcessResult r = run_load({"--server",
                                      server_->grpc_target(),
                                      "--clients",
                                      "2",
                                      "--base",
                                      kBase,
                                      "--detail",
                                      kDetail,
                                      "--dabs",
                                      "10",
                                      "--rate",
                                      "100",
                                      "--pause-ms",
                                      "0",
                                      flag,
                                      "first",
                                      "--drain-timeout",
                                      "120",
                                      "--json",
                                      json,
                                      "--quiet"},
                                     kRunBound);
    ASSERT_TRUE(r.status.exited) << r.status.describe();
    EXPECT_EQ(r.status.code, 0) << r.out << r.err;
    JsonReport rep;
    ASSERT_TRUE(parse_report(json, &rep));
    EXPECT_EQ(rep.number("totals.mirrors_checked"), 1) << "the first client of the one session";
    EXPECT_EQ(rep.number("totals.mismatches"), 0);
    const bool warned = r.err.find("--mirror is deprecated, use --replica") != std::string::npos;
    EXPECT_EQ(warned, flag == "--mirror") << r.err;
  }
}

TEST_F(Load, RampReportsTheHighestSustainedRate) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string json = json_path("ramp");
  // a bound no loopback run breaks: every step is sustained, the ramp stops at its cap
  const ProcessResult r = run_load({"--server",  server_->grpc_target(),
                                    "--clients", "2",
                                    "--ramp",    "--rate",
                                    "4",         "--ramp-factor",
                                    "2",         "--step-seconds",
                                    "1",         "--ramp-max-rate",
                                    "16",        "--ramp-p99-ms",
                                    "600000",    "--base",
                                    kBase,       "--detail",
                                    kDetail,     "--drain-timeout",
                                    "120",       "--json",
                                    json,        "--quiet"},
                                   kRunBound);
  ASSERT_TRUE(r.status.exited) << r.status.describe();
  EXPECT_EQ(r.status.code, 0) << r.out << r.err;
  JsonReport rep;
  ASSERT_TRUE(parse_report(json, &rep));
  const pb::Value* steps = rep.at("ramp.steps");
  ASSERT_NE(steps, nullptr) << rep.text;
  ASSERT_EQ(steps->list_value().values_size(), 3) << "4, 8, 16 dabs/s per client";
  double previous = 0;
  for (const pb::Value& s : steps->list_value().values()) {
    const auto& f = s.struct_value().fields();
    EXPECT_TRUE(f.at("sustained").bool_value()) << f.at("why").string_value();
    EXPECT_GT(f.at("rate_per_client").number_value(), previous);
    previous = f.at("rate_per_client").number_value();
  }
  EXPECT_EQ(rep.number("ramp.highest_sustained_rate_per_client"), 16);
  EXPECT_GT(rep.number("ramp.highest_sustained_dabs_per_s"), 0);
  EXPECT_EQ(rep.number("totals.mismatches"), 0);
  EXPECT_NE(r.out.find("highest sustained rate"), std::string::npos) << r.out;
}

TEST_F(Load, BrokenP99BoundExitsOne) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string json = json_path("bound");
  const ProcessResult r =
      run_load({"--server", server_->grpc_target(), "--clients", "2", "--duration", "1",
                "--max-p99-ms", "0.001", "--json", json, "--quiet"});
  ASSERT_TRUE(r.status.exited) << r.status.describe();
  EXPECT_EQ(r.status.code, 1) << "no dab comes back within a microsecond";
  JsonReport rep;
  ASSERT_TRUE(parse_report(json, &rep));
  EXPECT_EQ(rep.at("result.ok")->bool_value(), false);
  EXPECT_EQ(rep.number("totals.errors"), 0) << "the bound failed, nothing else";
  EXPECT_NE(rep.text.find("above --max-p99-ms"), std::string::npos) << rep.text;
}

TEST_F(Load, UnreachableServerExitsThree) {
  const std::string target = "127.0.0.1:" + std::to_string(closed_port());
  const auto started = Clock::now();
  const ProcessResult r =
      run_load({"--server", target, "--connect-timeout", "1", "--quiet"}, milliseconds(30000));
  ASSERT_TRUE(r.status.exited) << r.status.describe();
  EXPECT_EQ(r.status.code, 3) << r.out << r.err;
  EXPECT_NE(r.err.find("cannot reach"), std::string::npos) << r.err;
  EXPECT_LT(Clock::now() - started, std::chrono::seconds(20)) << "--connect-timeout bounds it";
}

TEST_F(Load, BadUsageExitsTwo) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  for (const std::vector<std::string>& flags :
       {std::vector<std::string>{"--clients", "0"},
        {"--rate", "fast"},
        {"--no-such-flag"},
        {"--tools", "draw,hammer"},
        {"--server", server_->grpc_target(), "--session", "nope"},
        {"--server", server_->grpc_target(), "--base", "dodecahedron"}}) {
    const ProcessResult r = run_load(flags, milliseconds(30000));
    std::string joined;
    for (const std::string& f : flags) joined += f + " ";
    ASSERT_TRUE(r.status.exited) << joined << r.status.describe();
    EXPECT_EQ(r.status.code, 2) << joined << "\n" << r.err;
  }
  const ProcessResult help = run_load({"--help"});
  EXPECT_EQ(help.status.code, 0);
  EXPECT_NE(help.out.find("--max-p99-ms"), std::string::npos);
}

}  // namespace
}  // namespace sculpt::integration
