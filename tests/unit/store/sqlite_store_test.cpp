// SqliteStore on real files: the conformance suite, then what only the SQLite store
// promises: the schema and the pragmas, rows really pruned and cascaded, foreign and newer
// files refused, group commit counted, and a store written by an earlier build read back.

#include "store/sqlite_store.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "support/temp_dir.h"
#include "unit/store/store_conformance.h"

namespace sculpt::store {
namespace {

namespace fs = std::filesystem;
using test::TempDir;

std::unique_ptr<SessionStore> open_sqlite(const std::string& dir, std::string* error) {
  return SqliteStore::open(dir, error);
}

INSTANTIATE_TEST_SUITE_P(Sqlite, StoreConformance,
                         ::testing::Values(StoreFactory{"Sqlite", &open_sqlite, {}, {}}));

// The database file of a store opened on `dir`.
std::string db_path(const TempDir& dir) { return dir.file("sculpt.db"); }

std::unique_ptr<SqliteStore> open_or_die(const std::string& dir) {
  std::string error;
  auto store = SqliteStore::open(dir, &error);
  EXPECT_NE(store, nullptr) << error;
  return store;
}

// One integer from a query on a separate raw connection (not the store's).
std::int64_t raw_int(const std::string& db_path, const char* sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  std::int64_t v = -1;
  if (sqlite3_prepare_v2(db, sql, -1, &s, nullptr) == SQLITE_OK && sqlite3_step(s) == SQLITE_ROW) {
    v = sqlite3_column_int64(s, 0);
  }
  sqlite3_finalize(s);
  sqlite3_close(db);
  return v;
}

void raw_exec(const std::string& db_path, const char* sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(
      sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr),
      SQLITE_OK);
  char* msg = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql, nullptr, nullptr, &msg), SQLITE_OK) << (msg ? msg : "");
  sqlite3_free(msg);
  sqlite3_close(db);
}

// The schema as SQLite keeps it: "type name: sql" per object, in name order.
std::vector<std::string> raw_schema(const std::string& db_path) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  std::vector<std::string> rows;
  EXPECT_EQ(sqlite3_prepare_v2(db,
                               "SELECT type, name, COALESCE(sql, '') FROM sqlite_master "
                               "ORDER BY name",
                               -1, &s, nullptr),
            SQLITE_OK);
  while (sqlite3_step(s) == SQLITE_ROW) {
    std::string row = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
    row += ' ';
    row += reinterpret_cast<const char*>(sqlite3_column_text(s, 1));
    row += ": ";
    row += reinterpret_cast<const char*>(sqlite3_column_text(s, 2));
    rows.push_back(std::move(row));
  }
  sqlite3_finalize(s);
  sqlite3_close(db);
  return rows;
}

TEST(SqliteStore, OpenCreatesTheDirectoryAndTheSchema) {
  TempDir tmp;
  const std::string nested = (tmp.path() / "a" / "b").string();
  auto store = open_or_die(nested);
  ASSERT_NE(store, nullptr);
  EXPECT_TRUE(fs::exists(fs::path(nested) / "sculpt.db"));
  EXPECT_EQ(store->path(), (fs::path(nested) / "sculpt.db").string());
  EXPECT_EQ(raw_int(store->path(), "SELECT version FROM schema_version"), kSchemaVersion);
  EXPECT_EQ(raw_int(store->path(), "PRAGMA application_id"), kApplicationId);
}

TEST(SqliteStore, TheServersStoreOfADataDirectoryIsItsSqliteFile) {
  TempDir tmp;
  std::string error;
  auto store = SessionStore::open(tmp.str(), &error);
  ASSERT_NE(store, nullptr) << error;
  const auto* sqlite = dynamic_cast<const SqliteStore*>(store.get());
  ASSERT_NE(sqlite, nullptr);
  EXPECT_EQ(sqlite->path(), db_path(tmp));
}

TEST(SqliteStore, ASqliteLocationIsItsDirectory) {
  TempDir tmp;
  std::string error;
  auto store = SessionStore::open("sqlite:" + tmp.str(), &error);
  ASSERT_NE(store, nullptr) << error;
  const auto* sqlite = dynamic_cast<const SqliteStore*>(store.get());
  ASSERT_NE(sqlite, nullptr);
  EXPECT_EQ(sqlite->path(), db_path(tmp));
}

TEST(SqliteStore, RunsInWalModeWithFullSync) {
  TempDir tmp;
  auto store = open_or_die(tmp.str());
  ASSERT_NE(store, nullptr);
  StoreSettings settings;
  ASSERT_TRUE(store->settings(&settings).is_ok());
  EXPECT_EQ(settings.journal_mode, "wal");
  EXPECT_EQ(settings.synchronous, 2);  // FULL
  EXPECT_TRUE(settings.foreign_keys);
  EXPECT_EQ(settings.schema_version, kSchemaVersion);
  EXPECT_EQ(settings.path, db_path(tmp));

  ASSERT_TRUE(store->create_session("s", "n", "primitive", "cube").is_ok());
  ASSERT_TRUE(append_one(*store, "s", 1, "x").is_ok());
  // WAL is a property of the file: a separate connection sees it, and the -wal file exists
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(db_path(tmp).c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &s, nullptr), SQLITE_OK);
  ASSERT_EQ(sqlite3_step(s), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(s, 0)), "wal");
  sqlite3_finalize(s);
  sqlite3_close(db);
  EXPECT_TRUE(fs::exists(db_path(tmp) + "-wal"));
}

TEST(SqliteStore, EmptyBlobsAreStoredAsBlobs) {
  // note: an empty payload bound carelessly becomes SQL NULL, which NOT NULL refuses
  TempDir tmp;
  auto store = open_or_die(tmp.str());
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "", "mesh", "").is_ok());
  ASSERT_TRUE(append_one(*store, "s", 1, "").is_ok());
  ASSERT_TRUE(store->put_checkpoint("s", 1, "").is_ok());
  EXPECT_EQ(raw_int(store->path(), "SELECT typeof(base) = 'blob' FROM sessions"), 1);
  EXPECT_EQ(raw_int(store->path(), "SELECT typeof(payload) = 'blob' FROM events"), 1);
  EXPECT_EQ(raw_int(store->path(), "SELECT typeof(payload) = 'blob' FROM snapshots"), 1);
}

TEST(SqliteStore, RefusedAppendsWriteNoRows) {
  TempDir tmp;
  auto store = open_or_die(tmp.str());
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "cube").is_ok());
  ASSERT_TRUE(store->append_events("s", 1, std::vector<std::string>{"one", "two"}).is_ok());
  EXPECT_FALSE(store->append_events("s", 2, std::vector<std::string>{"b", "c"}).is_ok());
  EXPECT_FALSE(store->append_events("s", 5, std::vector<std::string>{"b", "c"}).is_ok());
  EXPECT_EQ(raw_int(store->path(), "SELECT COUNT(*) FROM events"), 2);
}

TEST(SqliteStore, CheckpointsBeyondTheNewestTwoArePruned) {
  TempDir tmp;
  auto store = open_or_die(tmp.str());
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "cube").is_ok());
  for (std::int64_t seq = 1; seq <= 10; ++seq)
    ASSERT_TRUE(append_one(*store, "s", seq, "e").is_ok());
  for (std::int64_t seq : {0, 3, 6, 9, 9})
    ASSERT_TRUE(store->put_checkpoint("s", seq, "x").is_ok());
  EXPECT_EQ(raw_int(store->path(), "SELECT COUNT(*) FROM snapshots"), kCheckpointsKept);
}

TEST(SqliteStore, DeleteCascadesToEventsAndSnapshots) {
  TempDir tmp;
  auto store = open_or_die(tmp.str());
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "cube").is_ok());
  ASSERT_TRUE(store->create_session("keep", "n", "primitive", "cube").is_ok());
  ASSERT_TRUE(store->append_events("s", 1, std::vector<std::string>{"a", "b", "c"}).is_ok());
  ASSERT_TRUE(append_one(*store, "keep", 1, "k").is_ok());
  ASSERT_TRUE(store->put_checkpoint("s", 2, "s@2").is_ok());
  ASSERT_TRUE(store->delete_session("s").is_ok());
  EXPECT_EQ(raw_int(store->path(), "SELECT COUNT(*) FROM events WHERE session_id = 's'"), 0);
  EXPECT_EQ(raw_int(store->path(), "SELECT COUNT(*) FROM snapshots WHERE session_id = 's'"), 0);
  EXPECT_EQ(raw_int(store->path(), "SELECT COUNT(*) FROM events"), 1);  // "keep" untouched
}

TEST(SqliteStore, RefusesNewerSchemaForeignAndCorruptFiles) {
  {
    TempDir tmp;
    { ASSERT_NE(open_or_die(tmp.str()), nullptr); }
    const std::string newer = std::to_string(kSchemaVersion + 1);
    raw_exec(db_path(tmp), ("UPDATE schema_version SET version = " + newer).c_str());
    std::string error;
    EXPECT_EQ(SqliteStore::open(tmp.str(), &error), nullptr);
    EXPECT_NE(error.find("schema version " + newer), std::string::npos) << error;
    EXPECT_NE(error.find("newer"), std::string::npos) << error;
  }
  {
    TempDir tmp;
    { ASSERT_NE(open_or_die(tmp.str()), nullptr); }
    raw_exec(db_path(tmp), "DELETE FROM schema_version");
    std::string error;
    EXPECT_EQ(SqliteStore::open(tmp.str(), &error), nullptr);
    EXPECT_NE(error.find("invalid schema version 0"), std::string::npos) << error;
  }
  {
    TempDir tmp;  // some other application's SQLite database
    raw_exec(db_path(tmp), "PRAGMA application_id = 42; CREATE TABLE t(x);");
    std::string error;
    EXPECT_EQ(SqliteStore::open(tmp.str(), &error), nullptr);
    EXPECT_NE(error.find("another application"), std::string::npos) << error;
  }
  {
    TempDir tmp;  // not a database at all
    std::ofstream(db_path(tmp), std::ios::binary) << std::string(4096, 'g');
    std::string error;
    EXPECT_EQ(SqliteStore::open(tmp.str(), &error), nullptr);
    EXPECT_NE(error.find(db_path(tmp)), std::string::npos) << error;
  }
  {
    TempDir tmp;  // the data dir is a file
    const std::string file = tmp.file("file");
    std::ofstream(file) << "x";
    std::string error;
    EXPECT_EQ(SqliteStore::open(file, &error), nullptr);
    EXPECT_NE(error.find(file), std::string::npos) << error;
    EXPECT_EQ(SqliteStore::open("", &error), nullptr);
    EXPECT_NE(error.find("empty"), std::string::npos) << error;
  }
}

TEST(SqliteStore, CommitsCountsOneTransactionPerLoneAppend) {
  TempDir tmp;
  auto store = open_or_die(tmp.str());
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  EXPECT_EQ(store->commits(), 0u);
  ASSERT_TRUE(append_one(*store, "s", 1, "a").is_ok());
  const std::vector<std::string> two = {"b", "c"};
  ASSERT_TRUE(store->append_events("s", 2, two).is_ok());
  EXPECT_FALSE(append_one(*store, "s", 9, "gap").is_ok());
  EXPECT_EQ(store->commits(), 2u);  // the refused one committed nothing
}

// tests/data/store/v1.db was written by sculpt-server at 2e8c0fb, before the store had an
// interface (how: tests/data/store/README.md), schema version 1. It must open: migrated to
// the schema a new file gets, every row readable, its session without keys.
// (tests/unit/session/restore_compat_test.cpp restores it.)
TEST(SqliteStore, ReadsAStoreWrittenByAnEarlierBuild) {
  TempDir tmp;
  fs::copy_file(fs::path(SCULPT_TEST_DATA_DIR) / "store" / "v1.db", db_path(tmp));
  ASSERT_EQ(raw_int(db_path(tmp), "SELECT version FROM schema_version"), 1);
  TempDir fresh;
  { ASSERT_NE(open_or_die(fresh.str()), nullptr); }

  auto store = open_or_die(tmp.str());
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(raw_schema(db_path(tmp)), raw_schema(db_path(fresh)))
      << "a migrated file has the schema of a new one";
  EXPECT_EQ(raw_int(db_path(tmp), "SELECT version FROM schema_version"), kSchemaVersion);
  std::vector<SessionInfo> list;
  ASSERT_TRUE(store->list_sessions(&list).is_ok());
  ASSERT_EQ(list.size(), 1u);
  EXPECT_EQ(list[0].id, "YUgOshA5CEWNv5vx");
  EXPECT_EQ(list[0].name, "golden");
  EXPECT_EQ(list[0].last_seq, 18);
  EXPECT_FALSE(list[0].closed);
  StoredSession loaded;
  ASSERT_TRUE(store->load_session(list[0].id, &loaded).is_ok());
  EXPECT_EQ(loaded.base_kind, "mesh");
  EXPECT_EQ(loaded.base.size(), 5808u);
  EXPECT_TRUE(loaded.keys.empty()) << "a session stored before keys existed has none";
  std::optional<Checkpoint> snap;
  ASSERT_TRUE(store->latest_checkpoint(list[0].id, &snap).is_ok());
  ASSERT_TRUE(snap.has_value());
  EXPECT_EQ(snap->seq, 10);
  EXPECT_EQ(snap->payload.size(), 44184u);
  std::vector<Event> events;
  ASSERT_TRUE(read_all(*store, list[0].id, 0, &events).is_ok());
  ASSERT_EQ(events.size(), 18u);
  for (std::size_t i = 0; i < events.size(); ++i)
    EXPECT_EQ(events[i].seq, static_cast<std::int64_t>(i + 1));
}

// tests/data/store/v2.db was written by sculpt-server at 94c8e06 (schema version 2: access
// keys, before leases; how: tests/data/store/README.md). It opens migrated to the schema a
// new file gets, its key hashes byte for byte, its session never leased.
TEST(SqliteStore, ReadsAVersion2StoreWithItsKeys) {
  TempDir tmp;
  fs::copy_file(fs::path(SCULPT_TEST_DATA_DIR) / "store" / "v2.db", db_path(tmp));
  ASSERT_EQ(raw_int(db_path(tmp), "SELECT version FROM schema_version"), 2);
  TempDir fresh;
  { ASSERT_NE(open_or_die(fresh.str()), nullptr); }

  auto store = open_or_die(tmp.str());
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(raw_schema(db_path(tmp)), raw_schema(db_path(fresh)))
      << "a migrated file has the schema of a new one";
  EXPECT_EQ(raw_int(db_path(tmp), "SELECT version FROM schema_version"), kSchemaVersion);
  const std::string id = "3IOjewqibvEleZgU";
  StoredSession loaded;
  ASSERT_TRUE(store->load_session(id, &loaded).is_ok());
  EXPECT_EQ(loaded.info.name, "golden2");
  EXPECT_EQ(loaded.info.created_at_ms, 1797574987886);
  EXPECT_EQ(loaded.info.last_seq, 18);
  EXPECT_EQ(loaded.base_kind, "mesh");
  EXPECT_EQ(loaded.base.size(), 5808u);
  auto hex = [](const std::string& bytes) {
    static const char* digits = "0123456789ABCDEF";
    std::string out;
    for (const unsigned char c : bytes) {
      out.push_back(digits[c >> 4]);
      out.push_back(digits[c & 15]);
    }
    return out;
  };
  EXPECT_EQ(hex(loaded.keys.editor),
            "0564636F954841EBDA4985A0BB4E1FD03D2BA2F4F9BABE2762F84A98C7C300D8");
  EXPECT_EQ(hex(loaded.keys.viewer),
            "BC002F85B0C6F948775B8F3FDDD0D2693ADD27767E017AD3D18F4C1D5AFE29D7");
  std::optional<Checkpoint> snap;
  ASSERT_TRUE(store->latest_checkpoint(id, &snap).is_ok());
  ASSERT_TRUE(snap.has_value());
  EXPECT_EQ(snap->seq, 10);
  EXPECT_EQ(snap->payload.size(), 44184u);
  std::vector<Event> events;
  ASSERT_TRUE(read_all(*store, id, 0, &events).is_ok());
  ASSERT_EQ(events.size(), 18u);
  EXPECT_EQ(events[0].payload.size(), 29u);
  EXPECT_EQ(events[17].payload.size(), 6u);
  Lease lease;
  ASSERT_TRUE(store->read_lease(id, &lease).is_ok());
  EXPECT_EQ(lease.epoch, 0);
  EXPECT_TRUE(lease.owner.empty());
  // the migrated file takes leases and fenced appends like a new one
  ASSERT_TRUE(store->acquire_lease(id, "r1", "", 10'000, &lease).is_ok());
  EXPECT_EQ(lease.epoch, 1);
  const std::vector<std::string> one = {"e19"};
  EXPECT_TRUE(store->append_events(id, 19, one, lease.epoch).is_ok());
}

// Not a test: the cost of a durable append on this machine. Run with
//   sculpt_unit_tests --gtest_also_run_disabled_tests --gtest_filter='*DurableAppendCost*'
// (figures go into notes, never into assertions: STYLE.md, "Performance habits").
TEST(SqliteStoreTiming, DISABLED_DurableAppendCost) {
  TempDir tmp;
  auto store = open_or_die(tmp.str());
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("bench", "n", "primitive", "cube").is_ok());
  auto median_us = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return std::pair{v[v.size() / 2], v[v.size() * 9 / 10]};
  };
  const std::string payload(200, '\x42');  // about one serialized StrokeEvent dab
  std::int64_t seq = 0;
  std::vector<double> single;
  for (int i = 0; i < 1000; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_TRUE(append_one(*store, "bench", ++seq, payload).is_ok());
    single.push_back(
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
  }
  std::vector<double> batched;
  const std::vector<std::string> batch(10, payload);
  for (int i = 0; i < 300; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_TRUE(store->append_events("bench", seq + 1, batch).is_ok());
    seq += 10;
    batched.push_back(
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
  }
  const auto [s50, s90] = median_us(single);
  const auto [b50, b90] = median_us(batched);
  std::cout << "store: one-event append (200 B, durable): median " << s50 << " us, p90 " << s90
            << " us over 1000\n"
            << "store: 10-event append (10 x 200 B, one transaction): median " << b50 << " us, p90 "
            << b90 << " us over 300 (" << b50 / 10 << " us per event)\n"
            << "store: on " << tmp.str() << "\n";
}

}  // namespace
}  // namespace sculpt::store
