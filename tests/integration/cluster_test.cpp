// Sessions over many servers (docs/cluster.md), as a deployment runs them: a PostgreSQL of
// the test's own (tests/support/postgres_fixture.h), three real replicas on it, HAProxy in
// front from docker/haproxy.cfg itself, and sculptors over gRPC and WebSocket through the
// proxy. Each test breaks something (kill -9 of a replica, a partition by SIGSTOP past its
// lease, a PostgreSQL restart) while the sculptors keep sculpting, and then checks what a
// user relies on:
// - every acknowledged event is in the log, at the seq it was acknowledged with, once;
// - the sessions are served again, within the bound the lease gives (re-homing time);
// - every sculptor's mirror matches its session, whose mesh is what an offline replay of
//   the log gives (`sculpt-server replay --store`);
// - the log's lease epochs never decrease (never two owners writing).

#include <signal.h>

#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <set>
#include <thread>

#include "integration/haproxy_process.h"
#include "integration/support.h"
#include "integration/ws_participant.h"
#include "store/session_store.h"
#include "support/ports.h"
#include "support/postgres_fixture.h"

namespace sculpt::integration {
namespace {

constexpr int kReplicas = 3;
constexpr int kSessions = 8;
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr double kSlow = 4.0;  // every dab and replay is ~10x slower under the sanitizers
constexpr bool kSanitized = true;
#else
constexpr double kSlow = 1.0;
constexpr bool kSanitized = false;
#endif

milliseconds scaled(double ms) { return milliseconds(static_cast<long>(ms * kSlow)); }

// One sculptor: strokes on a session through the proxy, over gRPC or the WebSocket, on a
// thread of its own; it reconnects by itself whenever its stream ends (resuming its mirror)
// and restarts the stroke it was in. What it was acknowledged is kept, across reconnects.
class Sculptor {
 public:
  Sculptor(bool websocket, int grpc_port, int http_port, std::string session_id, int index)
      : websocket_(websocket),
        grpc_port_(grpc_port),
        http_port_(http_port),
        session_id_(std::move(session_id)),
        index_(index),
        client_(client::SessionClient::connect("127.0.0.1:" + std::to_string(grpc_port))) {}

  void start() {
    thread_ = std::thread([this] { run(); });
  }
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  ~Sculptor() { stop(); }

  // seq -> the event acknowledged at it
  std::map<std::uint64_t, v1::StrokeEvent> acked() const {
    std::lock_guard lock(mutex_);
    return acked_;
  }
  Clock::time_point last_ack() const {
    std::lock_guard lock(mutex_);
    return last_ack_;
  }
  int reconnects() const { return reconnects_; }
  int refused_unavailable() const { return refused_unavailable_; }
  const std::string& session_id() const { return session_id_; }
  bool websocket() const { return websocket_; }

  // After stop(): connects once more and waits until its mirror is at `seq` or beyond; its
  // (seq, checksum).
  std::optional<std::pair<std::uint64_t, std::uint64_t>> mirror_at(std::uint64_t seq) {
    for (int attempt = 0; attempt < 50; ++attempt) {
      if (websocket_) {
        WsParticipant p(http_port_, session_id_, name(), replica_.seq(), replica_);
        if (p.connected() && p.pump_until([&] { return p.replica().seq() >= seq; }, scaled(5000)))
          return std::pair(p.replica().seq(), p.replica().checksum());
      } else {
        Participant p(client_, session_id_, name(), 1'000'000, replica_.seq(), replica_);
        if (p.wait_replica_seq(seq, scaled(5000)))
          return std::pair(p.replica().seq(), p.replica().checksum());
      }
      std::this_thread::sleep_for(milliseconds(100));
    }
    return std::nullopt;
  }

 private:
  std::string name() const { return (websocket_ ? "ws-" : "grpc-") + std::to_string(index_); }

  // A stroke of 12 dabs on this sculptor's own latitude band.
  std::vector<v1::StrokeEvent> next_stroke() {
    const double lat = -0.9 + 0.25 * (index_ % 8);
    const double lon0 = 0.35 * static_cast<double>(strokes_++ % 18);
    return stroke(test_brush(), arc_dabs(12, lat, lon0, lon0 + 0.3));
  }

  void keep(std::uint64_t client_seq, std::uint64_t seq,
            const std::map<std::uint64_t, v1::StrokeEvent>& sent) {
    std::lock_guard lock(mutex_);
    const auto it = sent.find(client_seq);
    if (it != sent.end()) acked_[seq] = it->second;
    last_ack_ = Clock::now();
  }

  void run() {
    std::uint64_t client_seq = 1 + 100'000 * static_cast<std::uint64_t>(index_);
    while (!stop_) {
      const std::vector<v1::StrokeEvent> events = next_stroke();
      std::map<std::uint64_t, v1::StrokeEvent> sent;
      bool broken = false;
      if (websocket_) {
        WsParticipant p(http_port_, session_id_, name(), replica_.seq(), replica_);
        if (!p.connected() || !p.pump_until([&] { return p.joined.has_value(); }, scaled(3000))) {
          broken = true;
        }
        for (std::size_t i = 0; !broken && i < events.size() && !stop_; ++i) {
          v1::StrokeEvent e = events[i];
          const std::uint64_t cs = client_seq++;
          if (e.has_dab()) e.mutable_dab()->set_client_seq(cs);
          sent[cs] = e;
          if (!p.send(e, cs)) broken = true;
          p.pump_until([&] { return p.acks.count(cs) || p.errors.count(cs); }, scaled(2000));
          if (p.errors.count(cs) && p.errors[cs].code() == 14) ++refused_unavailable_;
          if (p.closed()) broken = true;
          std::this_thread::sleep_for(milliseconds(15));
        }
        p.pump_until([&] { return false; }, milliseconds(30));
        for (const auto& [cs, seq] : p.acks) keep(cs, seq, sent);
        replica_ = p.replica();
      } else {
        Participant p(client_, session_id_, name(), client_seq, replica_.seq(), replica_);
        if (!p.wait_ready(scaled(3000))) broken = true;
        for (std::size_t i = 0; !broken && i < events.size() && !stop_; ++i) {
          const std::uint64_t cs = p.send(events[i]);
          client_seq = p.next_client_seq();
          if (cs == 0) {
            broken = true;
            break;
          }
          sent[cs] = p.sent_events.back();
          p.wait_answered(cs, scaled(2000));
          if (p.errors.count(cs) && p.errors[cs].code() == 14) ++refused_unavailable_;
          if (p.stream().ended()) broken = true;
          std::this_thread::sleep_for(milliseconds(15));
        }
        p.pump_for(milliseconds(30));
        for (const auto& [cs, seq] : p.acks) keep(cs, seq, sent);
        replica_ = p.replica();
        client_seq = p.next_client_seq();
        if (!broken) p.stream().finish(milliseconds(2000));
      }
      if (broken) {
        ++reconnects_;
        std::this_thread::sleep_for(milliseconds(100));  // the client library's first backoff
      }
    }
  }

  const bool websocket_;
  const int grpc_port_, http_port_;
  const std::string session_id_;
  const int index_;
  client::SessionClient client_;
  client::Replica replica_;
  int strokes_ = 0;
  std::atomic<bool> stop_{false};
  std::atomic<int> reconnects_{0}, refused_unavailable_{0};
  mutable std::mutex mutex_;
  std::map<std::uint64_t, v1::StrokeEvent> acked_;
  Clock::time_point last_ack_{};
  std::thread thread_;
};

class Cluster : public ::testing::Test {
 protected:
  void SetUp() override {
    // note: 16 sculptors, 3 replicas, PostgreSQL and HAProxy at sanitizer speed do not fit 2
    // cores within the lease's bounds; the leases, fencing and hand-over run under the
    // sanitizers in the unit tests (Replicas.*, the store conformance suite)
    if (kSanitized) GTEST_SKIP() << "the cluster runs in the Release build";
    if (test::PostgresServer::skip_requested()) GTEST_SKIP() << "SCULPT_SKIP_POSTGRES=1";
    std::string error;
    pg_ = test::PostgresServer::shared(&error);
    ASSERT_NE(pg_, nullptr) << error;
    db_ = test::PostgresServer::database_for(dir_.str());
    ASSERT_TRUE(pg_->create_database(db_, &error)) << error;
    uri_ = pg_->uri(db_);
    for (int k = 0; k < kReplicas; ++k) {
      ports_.push_back({test::free_loopback_port(), test::free_loopback_port()});
      replicas_.push_back(std::make_unique<ServerProcess>(replica_options(k)));
      ASSERT_TRUE(replicas_.back()->start(&error)) << error;
    }
    HaproxyOptions proxy_options;
    proxy_options.replicas = ports_;
    proxy_ = std::make_unique<HaproxyProcess>(proxy_options);
    ASSERT_TRUE(proxy_->start(&error)) << error;
    store_ = store::SessionStore::open(uri_, &error);
    ASSERT_NE(store_, nullptr) << error;
  }

  void TearDown() override {
    sculptors_.clear();
    if (HasFailure()) {
      for (int k = 0; k < static_cast<int>(replicas_.size()); ++k)
        std::cerr << "--- replica " << k + 1 << " ---\n" << replicas_[k]->log_text() << "\n";
      if (proxy_) std::cerr << "--- haproxy ---\n" << proxy_->log_text() << "\n";
    }
    replicas_.clear();
    store_.reset();
    std::string error;
    if (pg_ && pg_->running()) pg_->drop_database(db_, &error);
  }

  ServerOptions replica_options(int k) const {
    ServerOptions o;
    o.store = uri_;
    const std::string grpc = std::to_string(ports_[k].grpc_port);
    o.extra_args = {"--grpc-port",
                    grpc,
                    "--http-port",
                    std::to_string(ports_[k].http_port),
                    "--replica-id",
                    replica_id(k),
                    "--advertise",
                    "127.0.0.1:" + grpc,
                    "--lease-ttl",
                    "2",
                    "--checkpoint-seconds",
                    "3",
                    "--open",
                    "--max-creates-per-hour",
                    "0",
                    "--max-engine-ms-per-second",
                    "100000",
                    "--max-queued-events",
                    "100000"};
    return o;
  }
  static std::string replica_id(int k) {
    std::string id = "r";  // note: appended, not `+`: GCC 12 reports a bogus -Wrestrict on it
    id += std::to_string(k + 1);
    return id;
  }

  // Creates the sessions through the proxy and starts two sculptors on each (one gRPC,
  // one WebSocket).
  void start_sculpting() {
    auto client = client::SessionClient::connect(proxy_->grpc_target());
    for (int i = 0; i < kSessions; ++i) {
      auto created = client.create_session("cluster-" + std::to_string(i), "icosphere:3");
      ASSERT_TRUE(created.status.ok()) << created.status.error_message();
      sessions_.push_back(created.value.session_id());
    }
    for (int i = 0; i < kSessions; ++i)
      for (const bool ws : {false, true})
        sculptors_.push_back(std::make_unique<Sculptor>(ws, proxy_->grpc_port(),
                                                        proxy_->http_port(), sessions_[i],
                                                        static_cast<int>(sculptors_.size())));
    for (auto& s : sculptors_) s->start();
  }

  // The replica whose lease of `id` is held now ("" when none).
  std::string owner_of(const std::string& id) {
    store::Lease lease;
    if (!store_->read_lease(id, &lease)) return "";
    return lease.held() ? lease.owner : "";
  }
  int index_of(const std::string& replica) const {
    for (int k = 0; k < kReplicas; ++k)
      if (replica_id(k) == replica) return k;
    return -1;
  }

  // Waits (bounded) until every session is owned and answers GetSession through the proxy.
  // Returns how long it took.
  std::optional<double> wait_all_served(milliseconds bound) {
    const auto t0 = Clock::now();
    auto client = client::SessionClient::connect(proxy_->grpc_target());
    client::RetryPolicy once;
    once.max_total = milliseconds(0);  // the poll below is the retry, every 20 ms
    client.set_retry(once);
    std::set<std::string> left(sessions_.begin(), sessions_.end());
    while (!left.empty()) {
      if (Clock::now() - t0 > bound) return std::nullopt;
      for (auto it = left.begin(); it != left.end();) {
        const auto r = client.get_session(*it);
        it = r.status.ok() ? left.erase(it) : std::next(it);
      }
      std::this_thread::sleep_for(milliseconds(20));
    }
    return std::chrono::duration<double>(Clock::now() - t0).count();
  }

  // Every sculptor acknowledged something after `t`.
  bool all_acked_after(Clock::time_point t, milliseconds bound) {
    const auto end = Clock::now() + bound;
    for (;;) {
      bool all = true;
      for (const auto& s : sculptors_) all = all && s->last_ack() > t;
      if (all) return true;
      if (Clock::now() > end) return false;
      std::this_thread::sleep_for(milliseconds(50));
    }
  }

  // Stops the sculptors and checks everything a user relies on (see the top of the file).
  // Every session's GetSession through the proxy, once two rounds 300 ms apart agree (the
  // strokes of the sculptors that left end by themselves, as new events).
  std::map<std::string, v1::SessionInfo> settled_infos() {
    auto client = client::SessionClient::connect(proxy_->grpc_target());
    std::map<std::string, v1::SessionInfo> infos;
    for (int round = 0; round < 20; ++round) {
      std::map<std::string, v1::SessionInfo> now;
      for (const std::string& id : sessions_) {
        const auto r = client.get_session(id);
        if (r.status.ok()) now[id] = r.value;
      }
      bool same = now.size() == sessions_.size();
      for (const auto& [id, info] : now)
        same = same && infos.count(id) && infos[id].seq() == info.seq();
      if (same) return now;
      infos = std::move(now);
      std::this_thread::sleep_for(milliseconds(300));
    }
    return infos;
  }

  void stop_and_check_convergence() {
    for (auto& s : sculptors_) s->stop();
    std::map<std::string, v1::SessionInfo> infos = settled_infos();
    auto client = client::SessionClient::connect(proxy_->grpc_target());
    for (const std::string& id : sessions_)
      ASSERT_TRUE(infos.count(id)) << "session " << id << " is not served";
    for (const std::string& id : sessions_) {
      SCOPED_TRACE("session " + id);
      const v1::SessionInfo& info = infos[id];
      // the log: every acknowledged event at its seq, once
      std::map<std::uint64_t, std::string> log;
      ASSERT_TRUE(store_->read_events(id, 0, [&](std::int64_t seq, std::string_view payload) {
        log[static_cast<std::uint64_t>(seq)] = std::string(payload);
        return true;
      }));
      EXPECT_EQ(log.size(), info.seq()) << "the log is gap-free up to the served seq";
      std::set<std::uint64_t> acked_seqs;
      std::size_t acked_events = 0;
      for (const auto& s : sculptors_) {
        if (s->session_id() != id) continue;
        for (const auto& [seq, event] : s->acked()) {
          ++acked_events;
          EXPECT_TRUE(acked_seqs.insert(seq).second) << "seq " << seq << " acknowledged twice";
          const auto it = log.find(seq);
          ASSERT_NE(it, log.end()) << "acknowledged seq " << seq << " is not in the log";
          v1::LoggedEvent logged;
          ASSERT_TRUE(logged.ParseFromString(it->second));
          EXPECT_EQ(logged.event().SerializeAsString(), event.SerializeAsString())
              << "seq " << seq << " holds another event than the one acknowledged";
        }
      }
      EXPECT_GT(acked_events, 0u);
      // the log alone gives the served mesh, and its owners came one after another
      const ProcessResult replay =
          run_process({server_binary(), "replay", "--store", uri_, "--session", id});
      ASSERT_TRUE(replay.status.exited && replay.status.code == 0) << replay.err;
      EXPECT_NE(replay.out.find("\"fingerprint\":\"" + hex64(info.mesh_fingerprint()) + "\""),
                std::string::npos)
          << replay.out;
      EXPECT_NE(replay.out.find("\"owners_ordered\":true"), std::string::npos) << replay.out;
      // every sculptor's mirror is the session's, compared at one seq (joining may take a
      // checkpoint by time, one more seq)
      for (const auto& s : sculptors_) {
        if (s->session_id() != id) continue;
        v1::SessionInfo now = info;
        std::optional<std::pair<std::uint64_t, std::uint64_t>> mirror;
        for (int attempt = 0; attempt < 5; ++attempt) {
          mirror = s->mirror_at(now.seq());
          ASSERT_TRUE(mirror.has_value())
              << (s->websocket() ? "websocket" : "grpc") << " sculptor never caught up";
          if (mirror->first == now.seq()) break;
          const auto again = client.get_session(id);
          ASSERT_TRUE(again.status.ok()) << again.status.error_message();
          now = again.value;
        }
        EXPECT_EQ(mirror->first, now.seq());
        EXPECT_EQ(mirror->second, now.mirror_checksum())
            << (s->websocket() ? "websocket" : "grpc") << " sculptor's mirror at seq " << now.seq()
            << " (" << s->reconnects() << " reconnects)";
      }
    }
  }

  test::TempDir dir_{"sculpt-cluster"};
  test::PostgresServer* pg_ = nullptr;
  std::string db_, uri_;
  std::vector<HaproxyReplica> ports_;
  std::vector<std::unique_ptr<ServerProcess>> replicas_;
  std::unique_ptr<HaproxyProcess> proxy_;
  std::unique_ptr<store::SessionStore> store_;
  std::vector<std::string> sessions_;
  std::vector<std::unique_ptr<Sculptor>> sculptors_;
};

// kill -9 of a replica mid-stroke: its sessions are served elsewhere within the lease's
// bound and nothing acknowledged is lost; then it comes back, and sessions move back (a
// hand-over) or stay, never with two owners.
TEST_F(Cluster, AKilledReplicasSessionsMoveAndComeBackLosingNothing) {
  start_sculpting();
  ASSERT_TRUE(all_acked_after(Clock::now(), scaled(15000))) << "sculpting did not start";
  std::this_thread::sleep_for(milliseconds(1500));
  // the replica owning the most sessions dies
  std::map<int, int> owned;
  for (const std::string& id : sessions_) ++owned[index_of(owner_of(id))];
  int victim = 0;
  for (const auto& [k, n] : owned)
    if (k >= 0 && n > owned[victim]) victim = k;
  ASSERT_GT(owned[victim], 0);
  const auto killed_at = Clock::now();
  replicas_[victim]->kill9();
  std::cout << "[ killed ] " << replica_id(victim) << " at "
            << std::chrono::duration_cast<milliseconds>(
                   std::chrono::system_clock::now().time_since_epoch())
                       .count() %
                   100000
            << " ms (Unix ms mod 100000)\n";
  const std::optional<double> rehome = wait_all_served(scaled(10000));
  ASSERT_TRUE(rehome.has_value()) << "the killed replica's sessions were not served again";
  std::cout << "[ figure ] re-homing after kill -9 of " << replica_id(victim) << " ("
            << owned[victim] << " sessions): " << *rehome << " s\n";
  EXPECT_LE(*rehome, 3.0 * kSlow) << "re-homing took longer than the lease bounds it";
  ASSERT_TRUE(all_acked_after(killed_at, scaled(10000))) << "some sculptor never resumed";
  for (const std::string& id : sessions_) EXPECT_NE(owner_of(id), replica_id(victim));

  // it comes back on its ports: the proxy routes its sessions to it again
  std::string error;
  ASSERT_TRUE(replicas_[victim]->start(&error)) << error;
  const auto back_at = Clock::now();
  std::this_thread::sleep_for(milliseconds(4000));
  ASSERT_TRUE(all_acked_after(back_at, scaled(10000))) << "some sculptor never resumed";
  stop_and_check_convergence();
}

// A partition: the owner stops (SIGSTOP) past its lease; another replica takes over; when it
// continues it notices, drops the sessions, and its writes are fenced off.
TEST_F(Cluster, APausedOwnerIsFencedOffAndDropsItsSessions) {
  start_sculpting();
  ASSERT_TRUE(all_acked_after(Clock::now(), scaled(15000))) << "sculpting did not start";
  const std::string victim_id = owner_of(sessions_[0]);
  const int victim = index_of(victim_id);
  ASSERT_GE(victim, 0);
  std::vector<std::string> theirs;
  for (const std::string& id : sessions_)
    if (owner_of(id) == victim_id) theirs.push_back(id);
  const auto paused_at = Clock::now();
  ASSERT_EQ(kill(replicas_[victim]->pid(), SIGSTOP), 0);
  std::this_thread::sleep_for(milliseconds(4000));  // past the 2 s lease
  for (const std::string& id : theirs) {
    const std::string now = owner_of(id);
    EXPECT_TRUE(now != victim_id) << "session " << id << " still leased to the paused replica";
  }
  ASSERT_EQ(kill(replicas_[victim]->pid(), SIGCONT), 0);
  // it notices: every session it held leaves it
  for (const std::string& id : theirs) {
    EXPECT_TRUE(replicas_[victim]->wait_for_log(
        {{"msg", "session leaves this replica"}, {"session", id}}, scaled(5000)))
        << "the resumed replica kept serving " << id;
  }
  ASSERT_TRUE(all_acked_after(paused_at, scaled(15000))) << "some sculptor never resumed";
  std::this_thread::sleep_for(milliseconds(2000));
  stop_and_check_convergence();
}

// PostgreSQL restarted under load: events are refused with UNAVAILABLE while it is down,
// nothing acknowledged is lost, and service resumes by itself.
TEST_F(Cluster, APostgresRestartRefusesEventsMeanwhileAndServiceResumes) {
  start_sculpting();
  ASSERT_TRUE(all_acked_after(Clock::now(), scaled(15000))) << "sculpting did not start";
  std::string error;
  ASSERT_TRUE(pg_->stop(&error)) << error;
  std::this_thread::sleep_for(milliseconds(3000));
  int refused = 0, reconnects = 0;
  for (const auto& s : sculptors_) {
    refused += s->refused_unavailable();
    reconnects += s->reconnects();
  }
  EXPECT_GT(refused + reconnects, 0) << "nothing was refused while the database was down";
  ASSERT_TRUE(pg_->start_again(&error)) << error;
  const auto up_at = Clock::now();
  ASSERT_TRUE(all_acked_after(up_at, scaled(20000))) << "service did not resume by itself";
  std::cout << "[ figure ] after the database came back, every sculptor was acknowledged within "
            << std::chrono::duration<double>(Clock::now() - up_at).count() << " s\n";
  stop_and_check_convergence();
}

}  // namespace
}  // namespace sculpt::integration
