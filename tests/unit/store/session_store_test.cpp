// SessionStore's own half: the location rule of open() and redact(), which every log line
// and metric naming a store passes through.

#include "store/session_store.h"

#include <gtest/gtest.h>

#include <string>

namespace sculpt::store {
namespace {

TEST(StoreLocation, RedactMasksTheUserInfoPassword) {
  EXPECT_EQ(SessionStore::redact("postgresql://sculpt:s3cret@db.example:5432/sculpt"),
            "postgresql://sculpt:***@db.example:5432/sculpt");
  EXPECT_EQ(SessionStore::redact("postgres://u:p%40ss@h/d?sslmode=require"),
            "postgres://u:***@h/d?sslmode=require");
}

TEST(StoreLocation, RedactMasksAPasswordParameter) {
  EXPECT_EQ(SessionStore::redact("postgresql://h/d?user=u&password=hunter2&sslmode=disable"),
            "postgresql://h/d?user=u&password=***&sslmode=disable");
  EXPECT_EQ(SessionStore::redact("postgresql:///d?password=hunter2"),
            "postgresql:///d?password=***");
}

TEST(StoreLocation, RedactKeepsWhatHasNoPassword) {
  EXPECT_EQ(SessionStore::redact("postgresql://sculpt@db:5432/sculpt"),
            "postgresql://sculpt@db:5432/sculpt");
  EXPECT_EQ(SessionStore::redact("postgresql://db/sculpt"), "postgresql://db/sculpt");
  EXPECT_EQ(SessionStore::redact("sqlite:/var/lib/sculpt"), "sqlite:/var/lib/sculpt");
  EXPECT_EQ(SessionStore::redact("/var/lib/a:b@c"), "/var/lib/a:b@c");
}

}  // namespace
}  // namespace sculpt::store
