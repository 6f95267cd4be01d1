// PostgresStore on a PostgreSQL server of the test's own (support/postgres_fixture.h, one
// per test binary run, a database per test): the conformance suite, then what only this
// store promises: appends of many sessions share commits, a lost connection is
// kUnavailable and heals after the server restarts with nothing acknowledged lost, and bad
// configuration (a malformed URI, a refused password, a missing database, a newer schema)
// is one sentence with no password in it.

#include "store/postgres_store.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <iostream>
#include <string>
#include <thread>
#include <vector>

#include "support/postgres_fixture.h"
#include "support/temp_dir.h"
#include "unit/store/store_conformance.h"

namespace sculpt::store {
namespace {

using test::PostgresServer;
using namespace std::chrono_literals;

// note: appended, not `"s" + std::to_string(i)`: GCC 12 reports a bogus -Wrestrict on that
std::string session_id(int i) {
  std::string id = "s";
  id += std::to_string(i);
  return id;
}

// Skipped only when asked (SCULPT_SKIP_POSTGRES=1); absent binaries otherwise fail the tests.
std::string skip_reason() {
  return PostgresServer::skip_requested() ? "SCULPT_SKIP_POSTGRES=1" : "";
}

std::unique_ptr<SessionStore> open_postgres(const std::string& location, std::string* error) {
  PostgresServer* pg = PostgresServer::shared(error);
  if (!pg) return nullptr;
  const std::string db = PostgresServer::database_for(location);
  if (!pg->create_database(db, error)) return nullptr;
  return PostgresStore::open(pg->uri(db), error);
}

void drop_postgres(const std::string& location) {
  if (PostgresServer* pg = PostgresServer::shared(nullptr))
    pg->drop_database(PostgresServer::database_for(location), nullptr);
}

INSTANTIATE_TEST_SUITE_P(Postgres, StoreConformance,
                         ::testing::Values(StoreFactory{"Postgres", &open_postgres, &drop_postgres,
                                                        &skip_reason}));

// A database of the test's own on the shared server, dropped at the end.
class PostgresStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (PostgresServer::skip_requested()) GTEST_SKIP() << "SCULPT_SKIP_POSTGRES=1";
    std::string error;
    pg_ = PostgresServer::shared(&error);
    ASSERT_NE(pg_, nullptr) << error;
    db_ = PostgresServer::database_for(dir_.str());
    ASSERT_TRUE(pg_->create_database(db_, &error)) << error;
  }
  void TearDown() override {
    if (!pg_) return;
    std::string error;
    EXPECT_TRUE(pg_->start_again(&error)) << error;  // a test that stopped it
    pg_->drop_database(db_, nullptr);
  }

  std::unique_ptr<PostgresStore> open() {
    std::string error;
    auto store = PostgresStore::open(pg_->uri(db_), &error);
    EXPECT_NE(store, nullptr) << error;
    return store;
  }
  // The sentence open() fails with.
  std::string open_error(const std::string& uri) {
    std::string error;
    auto store = PostgresStore::open(uri, &error);
    EXPECT_EQ(store, nullptr);
    return error;
  }

  PostgresServer* pg_ = nullptr;
  std::string db_;

 private:
  test::TempDir dir_{"sculpt-pg-test"};
};

TEST_F(PostgresStoreTest, TheServersStoreOfAPostgresUriIsAPostgresStore) {
  std::string error;
  auto store = SessionStore::open(pg_->uri(db_), &error);
  ASSERT_NE(store, nullptr) << error;
  const auto* pg = dynamic_cast<const PostgresStore*>(store.get());
  ASSERT_NE(pg, nullptr);
  EXPECT_EQ(pg->location().find(PostgresServer::kSharedPassword), std::string::npos);
  EXPECT_NE(pg->location().find(":***@"), std::string::npos) << pg->location();
}

TEST_F(PostgresStoreTest, EightSessionsAppendingAtOnceShareCommits) {
  auto store = open();
  ASSERT_NE(store, nullptr);
  constexpr int kSessions = 8;
  constexpr int kTicks = 40;
  for (int s = 0; s < kSessions; ++s)
    ASSERT_TRUE(store->create_session(session_id(s), "n", "primitive", "x").is_ok());
  const std::uint64_t before = store->commits();
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int s = 0; s < kSessions; ++s) {
    threads.emplace_back([&, s] {
      const std::string id = session_id(s);
      for (int t = 0; t < kTicks; ++t) {
        std::vector<std::string> four;
        for (int k = 1; k <= 4; ++k) four.push_back(payload_for(t * 4 + k));
        if (!store->append_events(id, t * 4 + 1, four).is_ok()) ++failures;
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures.load(), 0);
  const std::uint64_t commits = store->commits() - before;
  std::cout << "[ group    ] " << kSessions * kTicks << " appends in " << commits << " commits\n";
  EXPECT_LT(commits, static_cast<std::uint64_t>(kSessions * kTicks)) << "no commit was shared";
  for (int s = 0; s < kSessions; ++s) {
    std::vector<Event> events;
    ASSERT_TRUE(read_all(*store, session_id(s), 0, &events).is_ok());
    ASSERT_EQ(events.size(), static_cast<std::size_t>(kTicks * 4));
    for (const auto& e : events) EXPECT_EQ(e.payload, payload_for(e.seq));
  }
}

TEST_F(PostgresStoreTest, ALostConnectionIsUnavailableAndHealsAfterARestart) {
  // one writer appends without pause; the server is stopped under it and started again.
  // While it is down the appends are refused with kUnavailable; afterwards they go in again
  // by themselves, and the log holds every acknowledged event (an append whose outcome was
  // unknown is settled by reading the log's head again, as a session reloads)
  auto store = open();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  std::atomic<bool> stop{false};
  std::atomic<int> acknowledged{0}, unavailable_seen{0}, other_errors{0};
  std::vector<std::int64_t> acked_seqs;
  std::thread writer([&] {
    std::int64_t next = 1;
    const auto deadline = std::chrono::steady_clock::now() + 120s;
    while (!stop.load() && std::chrono::steady_clock::now() < deadline) {
      const Status s = append_one(*store, "s", next, payload_for(next));
      if (s.is_ok()) {
        acked_seqs.push_back(next++);
        ++acknowledged;
      } else if (s.code() == StoreCode::kUnavailable) {
        ++unavailable_seen;
        std::this_thread::sleep_for(20ms);
        StoredSession loaded;  // reload: the log's head decides the next seq
        if (store->load_session("s", &loaded).is_ok()) next = loaded.info.last_seq + 1;
      } else {
        ++other_errors;
        std::cerr << s.message() << "\n";
        std::this_thread::sleep_for(20ms);
      }
    }
  });
  const auto wait_for = [](const std::atomic<int>& counter, int at_least) {
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    while (counter.load() < at_least && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(5ms);
    return counter.load() >= at_least;
  };
  ASSERT_TRUE(wait_for(acknowledged, 50));
  std::string error;
  ASSERT_TRUE(pg_->stop(&error)) << error;
  EXPECT_TRUE(wait_for(unavailable_seen, 3)) << "appends went on while the server was down";
  Lease lease;
  EXPECT_EQ(store->read_lease("s", &lease).code(), StoreCode::kUnavailable);
  const int acked_while_down = acknowledged.load();
  ASSERT_TRUE(pg_->start_again(&error)) << error;
  EXPECT_TRUE(wait_for(acknowledged, acked_while_down + 50)) << "appends did not resume";
  stop = true;
  writer.join();
  EXPECT_EQ(other_errors.load(), 0);
  // every acknowledged event is in the log, byte for byte
  std::vector<Event> events;
  ASSERT_TRUE(read_all(*store, "s", 0, &events).is_ok());
  for (const std::int64_t seq : acked_seqs) {
    ASSERT_LE(seq, static_cast<std::int64_t>(events.size()));
    EXPECT_EQ(events[static_cast<std::size_t>(seq - 1)].payload, payload_for(seq));
  }
  for (std::size_t i = 0; i < events.size(); ++i)
    EXPECT_EQ(events[i].seq, static_cast<std::int64_t>(i + 1));
}

TEST_F(PostgresStoreTest, ARefusedPasswordIsOneSentenceWithoutThePassword) {
  const std::string wrong = "not-the-Password-42";
  const std::string error = open_error(pg_->uri_with_password(db_, wrong));
  EXPECT_NE(error.find("password authentication failed"), std::string::npos) << error;
  EXPECT_EQ(error.find(wrong), std::string::npos) << error;
  EXPECT_EQ(error.find(PostgresServer::kSharedPassword), std::string::npos) << error;
  EXPECT_EQ(error.find('\n'), std::string::npos) << error;
}

TEST_F(PostgresStoreTest, AMissingDatabaseIsNamed) {
  const std::string error = open_error(pg_->uri("no_such_database"));
  EXPECT_NE(error.find("\"no_such_database\" does not exist"), std::string::npos) << error;
  EXPECT_EQ(error.find(PostgresServer::kSharedPassword), std::string::npos) << error;
}

TEST_F(PostgresStoreTest, AMalformedUriIsRefusedWithoutItsPassword) {
  for (const std::string& uri : {std::string("postgresql://u:pw-secret-1@h/d?no_such_option=1"),
                                 std::string("postgresql://u:pw-secret-1@[::1/d")}) {
    const std::string error = open_error(uri);
    EXPECT_NE(error.find("malformed"), std::string::npos) << error;
    EXPECT_EQ(error.find("pw-secret-1"), std::string::npos) << error;
    EXPECT_EQ(error.find('\n'), std::string::npos) << error;
  }
}

TEST_F(PostgresStoreTest, ANewerSchemaIsRefused) {
  { ASSERT_NE(open(), nullptr); }  // creates the schema
  std::string error;
  ASSERT_TRUE(pg_->exec(db_, "UPDATE schema_version SET version = 7", &error)) << error;
  error = open_error(pg_->uri(db_));
  EXPECT_NE(error.find("schema version 7, newer than this build supports (1)"), std::string::npos)
      << error;
  EXPECT_EQ(error.find(PostgresServer::kSharedPassword), std::string::npos) << error;
}

TEST_F(PostgresStoreTest, ReplicasStartingAtOnceOnAnEmptyDatabaseAllOpenIt) {
  constexpr int kReplicas = 3;
  std::vector<std::unique_ptr<PostgresStore>> stores(kReplicas);
  std::vector<std::string> errors(kReplicas);
  std::atomic<int> ready{0};
  std::vector<std::thread> threads;
  for (int r = 0; r < kReplicas; ++r) {
    threads.emplace_back([&, r] {
      ++ready;
      while (ready.load() < kReplicas) std::this_thread::yield();
      stores[r] = PostgresStore::open(pg_->uri(db_), &errors[r]);
    });
  }
  for (auto& th : threads) th.join();
  for (int r = 0; r < kReplicas; ++r) EXPECT_NE(stores[r], nullptr) << errors[r];
  ASSERT_NE(stores[0], nullptr);
  ASSERT_TRUE(stores[0]->create_session("s", "n", "primitive", "x").is_ok());
  ASSERT_NE(stores[2], nullptr);
  EXPECT_EQ(last_seq_of(*stores[2], "s"), 0);
}

}  // namespace
}  // namespace sculpt::store
