// Hostile clients against the budgets (docs/server.md, "Budgets"): a flood of the most
// expensive legal dabs, a dab above the cost bound, a backlog beyond the queue bound that its
// sender leaves behind, SIGTERM in the middle of a flood and of a big creation. Each case
// checks the status and message the hostile client gets, that the server still answers, and
// that another session stroked by an honest participant keeps the fingerprint the offline
// replay gives.
//
// The flood's latency bounds are the one timed assertion of the suite (the issue asks for
// them); it prints its figures either way, and its failure message gives them too. Under the
// sanitizers (every dab about 10x slower) it is skipped: its figures would say nothing about
// the server, and the other cases check refusals and fingerprints there.

#include <atomic>
#include <cmath>
#include <iostream>
#include <random>
#include <sstream>
#include <thread>

#include "integration/support.h"

namespace sculpt::integration {
namespace {

using std::chrono::seconds;

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitized = true;
#else
constexpr bool kSanitized = false;
#endif

class HostileBudget : public ServerTest {};

// Smooth, radius 0.8, detail 0.02: a radius / detail ratio of 40, the dearest Smooth dab the
// default 50 ms bound admits (estimated at 48 ms; the radius 1.5 is refused).
v1::BrushSettings expensive_brush() {
  v1::BrushSettings b;
  b.set_tool(v1::BRUSH_TOOL_SMOOTH);
  b.set_radius(0.8f);
  b.set_strength(1.0f);
  b.set_detail_mode(v1::DETAIL_MODE_CONSTANT);
  b.set_detail_size(0.02f);
  return b;
}

v1::StrokeEvent random_dab(std::mt19937& rng) {
  std::uniform_real_distribution<double> lon(0.0, 6.283), lat(-1.2, 1.2);
  const v1::Vec3 p = sphere_point(lon(rng), lat(rng));
  return client::make_dab(p, p);
}

std::size_t count_errors(const Participant& p, grpc::StatusCode code, const std::string& words) {
  std::size_t n = 0;
  for (const auto& [seq, e] : p.errors)
    if (e.code() == static_cast<int>(code) && e.message().find(words) != std::string::npos) ++n;
  return n;
}

std::string first_error(const Participant& p) {
  return p.errors.empty() ? std::string("(none)") : p.errors.begin()->second.message();
}

// What a session logged of one participant that was its only sculptor: the acknowledged
// events in seq order, and once it has left, the StrokeEnd the server adds for a stroke
// left open.
std::vector<v1::StrokeEvent> acked_events(const Participant& p, bool left = true) {
  std::map<std::uint64_t, v1::StrokeEvent> by_seq;
  for (std::size_t i = 0; i < p.sent_client_seqs.size(); ++i)
    if (const auto it = p.acks.find(p.sent_client_seqs[i]); it != p.acks.end())
      by_seq[it->second] = p.sent_events[i];
  std::vector<v1::StrokeEvent> out;
  bool open = false;
  for (auto& [seq, e] : by_seq) {
    if (e.has_begin()) open = true;
    if (e.has_end()) open = false;
    out.push_back(std::move(e));
  }
  if (open && left) out.push_back(client::make_end());
  return out;
}

// Sends a begin and then dabs as fast as the server takes them until `until`: at most
// `window` unanswered (the attacker's connection buffer: an attacker spinning on its socket
// on this same 2-core machine would measure the test's CPU, not the server), then an end.
void flood(Participant& p, const v1::BrushSettings& brush, Clock::time_point until, unsigned seed,
           std::size_t window = 64) {
  std::mt19937 rng(seed);
  p.send(client::make_begin(brush));
  while (Clock::now() < until) {
    const auto room = [&] { return p.sent_client_seqs.size() - p.answered() < window; };
    if (!p.pump_until(room, std::chrono::duration_cast<milliseconds>(until - Clock::now()))) break;
    if (p.send(random_dab(rng)) == 0) break;
  }
  p.send(client::make_end());
}

// The victim's dabs: send time and latency to the Delta naming it.
struct Sample {
  Clock::time_point sent;
  double ms;
};

std::string figures(std::vector<double> ms) {
  std::ostringstream out;
  out << ms.size() << " dabs, p50 " << quantile(ms, 0.5) << " ms, p99 " << quantile(ms, 0.99)
      << " ms, max " << quantile(ms, 1.0) << " ms";
  return out.str();
}

// One stroke at `rate` dabs/s until `stop()`; every latency, keyed by send time.
std::vector<Sample> stroke_at_rate(Participant& p, double rate, const std::function<bool()>& stop) {
  const std::vector<v1::StrokeEvent> dabs = arc_dabs(2000, 0.3, 0.0, 60.0);
  std::map<std::uint64_t, Clock::time_point> sent_at;
  p.send(client::make_begin(test_brush()));
  const auto period =
      std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / rate));
  auto next = Clock::now();
  for (std::size_t i = 0; i < dabs.size() && !stop(); ++i) {
    const auto now = Clock::now();
    sent_at[p.send(dabs[i])] = now;
    next += period;
    if (next < now) next = now;  // fell behind (the test thread was descheduled): no burst
    p.pump_until([] { return false; },
                 std::chrono::duration_cast<milliseconds>(next - Clock::now()));
  }
  p.send(client::make_end());
  p.wait_all_answered();
  std::vector<Sample> out;
  for (std::size_t i = 0; i < p.delta_dabs.size() && i < p.delta_ms.size(); ++i)
    if (const auto it = sent_at.find(p.delta_dabs[i]); it != sent_at.end())
      out.push_back({it->second, p.delta_ms[i]});
  return out;
}

std::vector<double> window(const std::vector<Sample>& s, Clock::time_point from,
                           Clock::time_point to) {
  std::vector<double> ms;
  for (const Sample& x : s)
    if (x.sent >= from && x.sent < to) ms.push_back(x.ms);
  return ms;
}

// The session's fingerprint is the offline replay of `events` on `base`.
::testing::AssertionResult matches_replay(ServerTest& t, client::SessionClient& client,
                                          const std::string& id, const std::string& base,
                                          const std::vector<v1::StrokeEvent>& events,
                                          const std::string& work_dir) {
  const auto info = client.get_session(id);
  if (!info.ok()) return ::testing::AssertionFailure() << "GetSession: " << describe(info.status);
  std::string error;
  const auto want = replay_fingerprint(base, events, work_dir, &error);
  if (!want) return ::testing::AssertionFailure() << "replay: " << error;
  if (info.value.seq() != events.size())
    return ::testing::AssertionFailure() << "session " << id << " is at seq " << info.value.seq()
                                         << ", the acknowledged events are " << events.size();
  if (info.value.mesh_fingerprint() != *want)
    return ::testing::AssertionFailure()
           << "session " << id << " fingerprint " << hex64(info.value.mesh_fingerprint())
           << " != replay of its " << events.size() << " acknowledged events " << hex64(*want);
  (void)t;
  return ::testing::AssertionSuccess();
}

TEST_F(HostileBudget, FloodOfExpensiveDabsLeavesTheVictimItsLatency) {
  // note: under the sanitizers every dab takes ~10x longer: the victim's 60 dabs/s alone
  // then take most of a core, and the figures would say nothing about the server; the other
  // cases of this suite check the refusals and the fingerprints there
  if (kSanitized) GTEST_SKIP() << "the flood measures the Release server's latency";
  // note: the default budgets, named because the harness raises them for the other tests
  auto args = default_args();
  args.insert(args.end(), {"--max-engine-ms-per-second", "250", "--max-queued-events", "128"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string victim_id = create_session("icosphere:3", "victim").session_id();
  const std::string attack_ids[2] = {create_session("icosphere:5", "attack-a").session_id(),
                                     create_session("icosphere:5", "attack-b").session_id()};
  Participant victim(*client_, victim_id, "victim", 1);
  ASSERT_TRUE(victim.wait_ready());
  std::unique_ptr<Participant> attackers[2];
  for (int i = 0; i < 2; ++i) {
    attackers[i] = std::make_unique<Participant>(*client_, attack_ids[i], "attacker", 1);
    ASSERT_TRUE(attackers[i]->wait_ready());
  }

  // two attacker streams, 5 s of the dearest legal dabs as fast as they go, then they wait
  // for their answers and leave; the victim strokes at 60 dabs/s throughout and 1.5 s after
  const auto attack_start = Clock::now();
  const auto attack_end = attack_start + seconds(5);
  std::atomic<int> attackers_left{0};
  std::atomic<std::int64_t> left_at{0};
  std::vector<std::thread> threads;
  for (int i = 0; i < 2; ++i) {
    threads.emplace_back([&, i] {
      Participant& a = *attackers[i];
      flood(a, expensive_brush(), attack_end, 7u + static_cast<unsigned>(i));
      a.wait_all_answered();
      a.stream().finish();
      a.pump_for(milliseconds(100));  // what the stream still held
      if (++attackers_left == 2) left_at = Clock::now().time_since_epoch().count();
    });
  }
  const std::vector<Sample> samples = stroke_at_rate(victim, 60.0, [&] {
    const std::int64_t t = left_at.load();
    return t != 0 && Clock::now() > Clock::time_point(Clock::duration(t)) + milliseconds(1500);
  });
  for (std::thread& t : threads) t.join();
  ASSERT_NE(left_at.load(), 0);
  const auto left = Clock::time_point(Clock::duration(left_at.load()));

  // note: the first 200 ms are the attackers' burst being admitted; after attack_end they
  // drain what was admitted, wait for their answers and leave
  const std::vector<double> during = window(samples, attack_start + milliseconds(200), attack_end);
  const std::vector<double> after = window(samples, left, left + seconds(1));
  std::ostringstream report;
  report << "victim during the attack: " << figures(during) << "; within 1 s after the attackers "
         << "left: " << figures(after)
         << "; between: " << figures(window(samples, attack_end, left));
  for (int i = 0; i < 2; ++i) {
    const Participant& a = *attackers[i];
    report << "; attacker " << i << ": " << a.sent_client_seqs.size() << " sent, " << a.acks.size()
           << " applied, " << count_errors(a, grpc::StatusCode::RESOURCE_EXHAUSTED, "engine budget")
           << " refused over budget, " << a.errors.size() << " refused in all";
  }
  std::cerr << "[ info ] " << report.str() << "\n";
  const auto metrics = http_get(server_->http_port(), "/metrics");
  std::cerr << "[ info ] " << metric_lines_containing(metrics.body, "sculpt_dab_cost_ratio")
            << metric_lines_containing(metrics.body, "sculpt_dab_apply_seconds_sum")
            << metric_lines_containing(metrics.body, "sculpt_dabs_total") << "\n";

  EXPECT_TRUE(victim.errors.empty()) << first_error(victim);
  EXPECT_EQ(victim.answered(), victim.sent_client_seqs.size()) << "the victim lost answers";
  ASSERT_GE(during.size(), 200u) << report.str();
  ASSERT_GE(after.size(), 40u) << report.str();
  EXPECT_LT(quantile(during, 0.99), 50.0) << report.str();
  EXPECT_LT(quantile(after, 0.99), 30.0) << report.str();
  for (int i = 0; i < 2; ++i) {
    const Participant& a = *attackers[i];
    EXPECT_GT(count_errors(a, grpc::StatusCode::RESOURCE_EXHAUSTED, "engine budget"), 0u)
        << "attacker " << i << " was never refused: " << report.str();
    EXPECT_GT(a.acks.size(), 2u) << "attacker " << i << " got nothing done";
  }
  // the server answers, and every session is the replay of what it acknowledged
  ASSERT_NO_FATAL_FAILURE(connect());
  EXPECT_TRUE(matches_replay(*this, *client_, victim_id, "icosphere:3", acked_events(victim),
                             server_->data_dir()));
  for (int i = 0; i < 2; ++i)
    EXPECT_TRUE(matches_replay(*this, *client_, attack_ids[i], "icosphere:5",
                               acked_events(*attackers[i]), server_->data_dir()));
}

TEST_F(HostileBudget, ADabAboveTheCostBoundIsRefusedNamingTheRatio) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string honest_id = create_session("icosphere:3", "honest").session_id();
  const std::string id = create_session("icosphere:5", "hostile").session_id();
  Participant honest(*client_, honest_id, "honest", 1);
  Participant hostile(*client_, id, "hostile", 1000);
  ASSERT_TRUE(honest.wait_ready());
  ASSERT_TRUE(hostile.wait_ready());
  v1::BrushSettings huge = expensive_brush();
  huge.set_radius(1.5f);  // the dab: ratio 75
  std::mt19937 rng(3);
  ASSERT_TRUE(send_all(hostile, {client::make_begin(huge), random_dab(rng)}));
  ASSERT_TRUE(send_all(honest, stroke(test_brush(), arc_dabs(40, 0.2, 0.0, 1.0))));

  ASSERT_EQ(hostile.errors.size(), 1u);
  const v1::EventError& e = hostile.errors.begin()->second;
  EXPECT_EQ(e.code(), static_cast<int>(grpc::StatusCode::RESOURCE_EXHAUSTED)) << e.message();
  EXPECT_NE(e.message().find("radius / detail size = 75.0"), std::string::npos) << e.message();
  EXPECT_NE(e.message().find("above the bound of 50 ms"), std::string::npos) << e.message();
  EXPECT_NE(e.message().find("the largest ratio accepted for this tool is 40."), std::string::npos)
      << e.message();
  EXPECT_TRUE(honest.errors.empty()) << first_error(honest);
  // nothing applied but the begin, and the honest session is its replay
  EXPECT_TRUE(matches_replay(*this, *client_, id, "icosphere:5",
                             acked_events(hostile, /*left=*/false), server_->data_dir()));
  EXPECT_TRUE(matches_replay(*this, *client_, honest_id, "icosphere:3", acked_events(honest),
                             server_->data_dir()));
}

TEST_F(HostileBudget, ABacklogBeyondTheQueueBoundIsRefusedAndDroppedWhenItsSenderLeaves) {
  // note: a budget too large to matter, so the queue bound is what refuses
  auto args = default_args();
  args.insert(args.end(), {"--max-engine-ms-per-second", "1000000", "--max-queued-events", "16"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string honest_id = create_session("icosphere:3", "honest").session_id();
  const std::string id = create_session("icosphere:5", "hostile").session_id();
  Participant honest(*client_, honest_id, "honest", 1);
  Participant hostile(*client_, id, "hostile", 1000);
  ASSERT_TRUE(honest.wait_ready());
  ASSERT_TRUE(hostile.wait_ready());
  std::mt19937 rng(5);
  hostile.send(client::make_begin(expensive_brush()));
  for (int i = 0; i < 300; ++i) hostile.send(random_dab(rng));
  // leave at once with a backlog: the server drops it, answers nothing more of it, and acks
  // (before the stream ends) everything it applied
  const grpc::Status end = hostile.stream().finish(seconds(10));
  hostile.pump_for(milliseconds(100));
  EXPECT_TRUE(end.ok()) << describe(end);
  ASSERT_TRUE(send_all(honest, stroke(test_brush(), arc_dabs(40, 0.2, 0.0, 1.0))));

  const std::size_t queue_full =
      count_errors(hostile, grpc::StatusCode::RESOURCE_EXHAUSTED, "wait to be applied");
  const std::string message = first_error(hostile);
  EXPECT_GT(queue_full, 0u) << message;
  EXPECT_NE(message.find("more than 16 of your events wait to be applied"), std::string::npos)
      << message;
  EXPECT_LT(hostile.answered(), hostile.sent_client_seqs.size())
      << "every event was answered: nothing was left queued to drop";
  const auto metrics = http_get(server_->http_port(), "/metrics");
  EXPECT_GT(metric_sum(metrics.body, "sculpt_events_dropped_total").value_or(0), 0.0);
  std::cerr << "[ info ] " << hostile.sent_client_seqs.size() << " sent, " << hostile.acks.size()
            << " applied, " << queue_full << " refused (queue full), "
            << hostile.sent_client_seqs.size() - hostile.answered() << " dropped at the leave\n";
  EXPECT_TRUE(honest.errors.empty()) << first_error(honest);
  EXPECT_TRUE(matches_replay(*this, *client_, id, "icosphere:5", acked_events(hostile),
                             server_->data_dir()));
  EXPECT_TRUE(matches_replay(*this, *client_, honest_id, "icosphere:3", acked_events(honest),
                             server_->data_dir()));
}

TEST_F(HostileBudget, SigtermDuringAFloodExitsWithinThreeSecondsAndKeepsEveryAckedEvent) {
  // note: budgets too large to matter, so that the strands hold a long backlog at the signal
  auto args = default_args();
  args.insert(args.end(),
              {"--max-engine-ms-per-second", "1000000", "--max-queued-events", "10000"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const std::string victim_id = create_session("icosphere:3", "victim").session_id();
  const std::string attack_id = create_session("icosphere:5", "attack").session_id();
  Participant victim(*client_, victim_id, "victim", 1);
  Participant attacker(*client_, attack_id, "attacker", 1);
  ASSERT_TRUE(victim.wait_ready());
  ASSERT_TRUE(attacker.wait_ready());
  std::thread flooding([&] {
    flood(attacker, expensive_brush(), Clock::now() + seconds(3), 11, /*window=*/100000);
    attacker.pump_until([] { return false; }, seconds(5));  // until the server ends it
  });
  std::atomic<bool> stop{false};
  std::thread stroking([&] { stroke_at_rate(victim, 60.0, [&] { return stop.load(); }); });
  std::this_thread::sleep_for(milliseconds(1500));
  const auto t0 = Clock::now();
  const ExitStatus exit = server_->terminate(seconds(10));
  const double exit_s = std::chrono::duration<double>(Clock::now() - t0).count();
  stop = true;
  stroking.join();
  flooding.join();
  std::cerr << "[ info ] SIGTERM to exit: " << exit_s << " s; attacker " << attacker.acks.size()
            << " acked of " << attacker.sent_client_seqs.size() << " sent; victim "
            << victim.acks.size() << " acked\n";
  EXPECT_TRUE(exit.exited && exit.code == 0) << exit.describe();
  // note: the 3 s bound is the Release server's; under the sanitizers the last dab and flush
  // before the stop take ~10x longer
  EXPECT_LT(exit_s, kSanitized ? 8.0 : 3.0)
      << "SIGTERM took " << exit_s << " s with a backlog queued";
  EXPECT_GT(attacker.sent_client_seqs.size(), attacker.answered())
      << "no backlog was queued at the signal";

  std::string error;
  ASSERT_TRUE(server_->restart(&error)) << error;
  ASSERT_NO_FATAL_FAILURE(connect());
  EXPECT_TRUE(matches_replay(*this, *client_, attack_id, "icosphere:5", acked_events(attacker),
                             server_->data_dir()));
  EXPECT_TRUE(matches_replay(*this, *client_, victim_id, "icosphere:3", acked_events(victim),
                             server_->data_dir()));
}

TEST_F(HostileBudget, SigtermDuringABigCreationExitsWithinThreeSecondsAndStoresNothing) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string kept = create_session("icosphere:2", "kept").session_id();
  // icosphere:8 (1.3 M faces) takes seconds to build and encode
  grpc::Status created;
  std::thread creating(
      [&] { created = client_->create_session("big", "icosphere:8", milliseconds(60000)).status; });
  std::this_thread::sleep_for(milliseconds(300));  // the build under way
  const auto t0 = Clock::now();
  const ExitStatus exit = server_->terminate(seconds(15));
  const double exit_s = std::chrono::duration<double>(Clock::now() - t0).count();
  creating.join();
  std::cerr << "[ info ] SIGTERM during an icosphere:8 creation to exit: " << exit_s << " s\n";
  EXPECT_TRUE(exit.exited && exit.code == 0) << exit.describe();
  EXPECT_LT(exit_s, kSanitized ? 8.0 : 3.0)
      << "SIGTERM took " << exit_s << " s with a creation building";
  EXPECT_EQ(created.error_code(), grpc::StatusCode::UNAVAILABLE) << describe(created);

  // nothing of it was stored: the restarted server holds the one session it acknowledged
  std::string error;
  ASSERT_TRUE(server_->restart(&error)) << error;
  ASSERT_NO_FATAL_FAILURE(connect());
  const auto listed = operator_->list_sessions();
  ASSERT_TRUE(listed.ok()) << describe(listed.status);
  ASSERT_EQ(listed.value.sessions_size(), 1);
  EXPECT_EQ(listed.value.sessions(0).session_id(), kept);
}

TEST_F(HostileBudget, BeyondTheMemoryBudgetNewSessionsAndGrowthAreRefused) {
  // note: icosphere:6 and :5 take some 55 MB of the 60 (MemoryBudget::kBytesPerFace); no dab
  // cost bound, so that a dab can ask for more growth than the room left
  auto args = default_args();
  args.insert(args.end(), {"--max-memory", "60000000", "--max-dab-ms", "1000000"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  create_session("icosphere:6", "big");
  const std::string id = create_session("icosphere:5", "second").session_id();
  const auto third = client_->create_session("third", "icosphere:5");
  EXPECT_EQ(third.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
      << describe(third.status);
  EXPECT_NE(third.status.error_message().find("memory budget (--max-memory 60000000 bytes) "
                                              "leaves no room for a session of 20480 faces"),
            std::string::npos)
      << third.status.error_message();
  const auto metrics = http_get(server_->http_port(), "/metrics");
  EXPECT_EQ(metric_sum(metrics.body, "sculpt_sessions").value_or(-1), 2.0);
  const double estimate = metric_sum(metrics.body, "sculpt_memory_estimate_bytes").value_or(0);
  std::cerr << "[ info ] 102,400 faces in two sessions: estimate " << estimate
            << " bytes, server RSS " << server_->rss_bytes() << " bytes\n";

  Participant p(*client_, id, "grower", 1);
  ASSERT_TRUE(p.wait_ready());
  v1::BrushSettings fine = expensive_brush();
  fine.set_radius(1.0f);
  fine.set_detail_size(0.005f);  // 125,000 cells: some 30 MB of new faces at most
  std::mt19937 rng(9);
  ASSERT_TRUE(send_all(p, stroke(test_brush(), arc_dabs(5, 0.2, 0.0, 0.3))));
  ASSERT_TRUE(send_all(p, {client::make_begin(fine), random_dab(rng)}));
  ASSERT_EQ(p.errors.size(), 1u);
  const v1::EventError& e = p.errors.begin()->second;
  EXPECT_EQ(e.code(), static_cast<int>(grpc::StatusCode::RESOURCE_EXHAUSTED)) << e.message();
  EXPECT_NE(e.message().find("memory budget (--max-memory 60000000 bytes) leaves no room"),
            std::string::npos)
      << e.message();
  EXPECT_NE(e.message().find("nothing was applied"), std::string::npos) << e.message();
  EXPECT_TRUE(matches_replay(*this, *client_, id, "icosphere:5", acked_events(p, /*left=*/false),
                             server_->data_dir()));
}

}  // namespace
}  // namespace sculpt::integration
