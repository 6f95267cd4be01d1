#pragma once
// The SessionStore contract (store/session_store.h) as a test suite that every
// implementation must pass, unchanged. The tests use the interface alone; an implementation
// runs them by instantiating the suite with a factory of its own, as sqlite_store_test.cpp
// does:
//
//   INSTANTIATE_TEST_SUITE_P(Sqlite, StoreConformance,
//                            ::testing::Values(StoreFactory{"Sqlite", &open_sqlite, {}, {}}));
//
// The suite itself is in store_conformance_test.cpp.

#include <gtest/gtest.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "store/session_store.h"
#include "support/temp_dir.h"

namespace sculpt::store {

struct StoreFactory {
  std::string name;  // for gtest's messages
  // Opens the store at `location`, a fresh directory the test owns. Opening the same
  // location again, after the previous store was destroyed (or its process killed), must
  // give back everything that store made durable. Null (with *error set) fails the test.
  // Must also work in a child process made by fork().
  std::function<std::unique_ptr<SessionStore>(const std::string& location, std::string* error)>
      open;
  // Optional: removes what the store of `location` keeps outside that directory (a
  // database on a server); called once at the end of every test.
  std::function<void(const std::string& location)> drop;
  // Optional: a reason to skip the suite (its backend is absent and the environment says
  // to skip); empty: run.
  std::function<std::string()> skip;
};

inline void PrintTo(const StoreFactory& f, std::ostream* os) { *os << f.name; }

class StoreConformance : public ::testing::TestWithParam<StoreFactory> {
 protected:
  void SetUp() override {
    if (!GetParam().skip) return;
    if (const std::string why = GetParam().skip(); !why.empty()) GTEST_SKIP() << why;
  }
  ~StoreConformance() override {
    if (GetParam().drop) GetParam().drop(location());
  }

  // The store at location(), opened (again) through the factory; EXPECTs success.
  std::unique_ptr<SessionStore> open_store() const {
    std::string error;
    auto store = GetParam().open(location(), &error);
    EXPECT_NE(store, nullptr) << error;
    return store;
  }
  std::string location() const { return dir_.str(); }

 private:
  test::TempDir dir_{"sculpt-store-test"};
};

// One event as read back.
struct Event {
  std::int64_t seq = 0;
  std::string payload;
};

// append_events() of one payload.
Status append_one(SessionStore& store, const std::string& id, std::int64_t seq,
                  std::string payload);

// read_events() into *out (cleared first; left empty on an error).
Status read_all(SessionStore& store, const std::string& id, std::int64_t after_seq,
                std::vector<Event>* out);

// The session's last seq as load_session() reports it; -1 (and a test failure) on an error.
std::int64_t last_seq_of(SessionStore& store, const std::string& id);

// Deterministic binary payload for an event: lengths 0..299, every byte value, NULs.
std::string payload_for(std::int64_t seq);

// Every byte value once, then five NULs (trailing NULs must survive too).
std::string all_byte_values();

}  // namespace sculpt::store
