// Store benchmarks: SqliteStore against PostgresStore (server/store/), on this machine's
// disk; PostgreSQL is a server of the benchmark's own (tests/support/postgres_fixture.h:
// initdb in a temp folder, default durability: fsync on, synchronous_commit on), SQLite a
// file in another temp folder of the same file system.
//
//   Append/<store>      one 200-byte event appended and waited for (append_events): the
//                       latency of a durable append. Time column: one append.
//   EightSessions/<store>  a tick of 8 sessions appending 4 events each, async
//                       (append_events_async), up to 2 ticks in flight, as the server's
//                       sessions flush without waiting. items_per_second: events/s;
//                       commits/tick: transactions per tick (group commit shares them).
//
// Run alternately, medians (docs/cluster.md, "Store"):
//   build/release/bench/sculpt_store_bench --benchmark_repetitions=5
//     --benchmark_enable_random_interleaving=true --benchmark_report_aggregates_only=true

#include <benchmark/benchmark.h>

#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "store/postgres_store.h"
#include "store/sqlite_store.h"
#include "support/postgres_fixture.h"
#include "support/temp_dir.h"

namespace {

using namespace sculpt::store;

std::string payload(std::int64_t seq) {
  std::string p(200, '\0');
  for (std::size_t i = 0; i < p.size(); ++i)
    p[i] = static_cast<char>((static_cast<std::uint64_t>(seq) * 131u + i * 7u) & 0xffu);
  return p;
}

// The stores under test, made once per run; each benchmark gets fresh sessions.
struct Backends {
  sculpt::test::TempDir sqlite_dir{"sculpt-store-bench"};
  std::unique_ptr<sculpt::test::PostgresServer> pg;
  std::unique_ptr<SqliteStore> sqlite;
  std::unique_ptr<PostgresStore> postgres;
  std::string error;

  Backends() {
    sqlite = SqliteStore::open(sqlite_dir.str(), &error);
    pg = sculpt::test::PostgresServer::start({}, &error);
    if (pg && pg->create_database("bench", &error))
      postgres = PostgresStore::open(pg->uri("bench"), &error);
  }
  static Backends& get() {
    static Backends b;
    return b;
  }
  SessionStore* store(int which) {
    return which == 0 ? static_cast<SessionStore*>(sqlite.get()) : postgres.get();
  }
  std::uint64_t commits(int which) const {
    return which == 0 ? sqlite->commits() : postgres->commits();
  }
};

// A session id not used before in this run.
std::string fresh_session(SessionStore& store) {
  static int n = 0;
  std::string id = "b";
  id += std::to_string(++n);
  store.create_session(id, "bench", "primitive", "icosphere:3");
  return id;
}

void Append(benchmark::State& state) {
  const int which = static_cast<int>(state.range(0));
  SessionStore* store = Backends::get().store(which);
  if (!store) return state.SkipWithError(Backends::get().error.c_str());
  const std::string id = fresh_session(*store);
  std::int64_t seq = 0;
  for (auto _ : state) {
    ++seq;
    const std::vector<std::string> one = {payload(seq)};
    if (!store->append_events(id, seq, one).is_ok()) return state.SkipWithError("append failed");
  }
  state.SetItemsProcessed(state.iterations());
}

void EightSessions(benchmark::State& state) {
  constexpr int kSessions = 8;
  constexpr int kEvents = 4;
  constexpr int kTicksInFlight = 2;
  const int which = static_cast<int>(state.range(0));
  SessionStore* store = Backends::get().store(which);
  if (!store) return state.SkipWithError(Backends::get().error.c_str());
  std::vector<std::string> ids;
  for (int s = 0; s < kSessions; ++s) ids.push_back(fresh_session(*store));
  std::mutex mu;
  std::condition_variable cv;
  int outstanding = 0;  // batches queued and not yet answered
  bool failed = false;
  std::int64_t next = 1;
  const std::uint64_t commits_before = Backends::get().commits(which);
  for (auto _ : state) {
    {
      std::unique_lock lock(mu);
      cv.wait(lock, [&] { return outstanding <= (kTicksInFlight - 1) * kSessions; });
      outstanding += kSessions;
    }
    for (const std::string& id : ids) {
      std::vector<std::string> batch;
      for (int k = 0; k < kEvents; ++k) batch.push_back(payload(next + k));
      store->append_events_async(id, next, std::move(batch), [&](Status s) {
        std::lock_guard lock(mu);
        failed = failed || !s.is_ok();
        --outstanding;
        cv.notify_all();
      });
    }
    next += kEvents;
  }
  {
    std::unique_lock lock(mu);
    cv.wait(lock, [&] { return outstanding == 0; });
  }
  if (failed) return state.SkipWithError("an append failed");
  state.SetItemsProcessed(state.iterations() * kSessions * kEvents);
  state.counters["commits/tick"] =
      static_cast<double>(Backends::get().commits(which) - commits_before) /
      static_cast<double>(state.iterations());
}

void stores(benchmark::internal::Benchmark* b) {
  b->ArgName("store")->Arg(0)->Arg(1)->UseRealTime()->Unit(benchmark::kMicrosecond);
}

BENCHMARK(Append)->Apply(stores);
BENCHMARK(EightSessions)->Apply(stores);

}  // namespace

int main(int argc, char** argv) {
  std::printf("store 0: SqliteStore, store 1: PostgresStore\n");
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
