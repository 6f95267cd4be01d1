// `sculpt-server serve --store ...` with a store it cannot open: one clear line on stderr,
// exit status 2, never a password, never listening. The PostgreSQL cases run against a
// server of the test's own (support/postgres_fixture.h).

#include <gtest/gtest.h>

#include <chrono>
#include <string>
#include <vector>

#include "integration/server_process.h"
#include "support/postgres_fixture.h"
#include "support/temp_dir.h"

namespace sculpt::integration {
namespace {

using std::chrono::milliseconds;
using test::PostgresServer;

// The non-empty lines of `text`.
std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  for (std::size_t start = 0; start < text.size();) {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    if (end > start) out.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  return out;
}

ProcessResult serve_with(const std::vector<std::string>& store_flags) {
  std::vector<std::string> argv = {server_binary(), "serve", "--bind",      "127.0.0.1",
                                   "--grpc-port",   "0",     "--http-port", "0"};
  argv.insert(argv.end(), store_flags.begin(), store_flags.end());
  return run_process(argv, milliseconds(30000));
}

TEST(StoreConfig, AStoreThatCannotBeOpenedIsOneLineAndExitStatus2) {
  if (PostgresServer::skip_requested()) GTEST_SKIP() << "SCULPT_SKIP_POSTGRES=1";
  std::string error;
  PostgresServer* pg = PostgresServer::shared(&error);
  ASSERT_NE(pg, nullptr) << error;
  ASSERT_TRUE(pg->create_database("newer", &error)) << error;
  ASSERT_TRUE(pg->exec("newer",
                       "CREATE TABLE schema_version(version integer NOT NULL);"
                       "INSERT INTO schema_version VALUES(9)",
                       &error))
      << error;
  const std::string wrong = "wrong-Passw0rd-77";
  struct Case {
    std::string store;
    std::string message;  // in the line
  };
  const std::vector<Case> cases = {
      {"postgresql://sculpt:" + wrong + "@127.0.0.1:" + std::to_string(pg->port()) +
           "/newer?no_such_option=1",
       "is malformed"},
      {pg->uri_with_password("newer", wrong), "password authentication failed"},
      {pg->uri("newer"), "schema version 9, newer than this build supports"},
      {pg->uri("no_such_db"), "no_such_db\\\" does not exist"},  // logfmt escapes the quote
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.message);
    const ProcessResult r = serve_with({"--store", c.store});
    EXPECT_TRUE(r.status.exited) << r.status.describe();
    EXPECT_EQ(r.status.code, 2) << r.err;
    const std::vector<std::string> lines = lines_of(r.err);
    ASSERT_EQ(lines.size(), 1u) << r.err;
    EXPECT_NE(lines[0].find(c.message), std::string::npos) << lines[0];
    EXPECT_NE(lines[0].find("msg=\"cannot open the store\""), std::string::npos) << lines[0];
    EXPECT_EQ(r.err.find(wrong), std::string::npos) << "a password in: " << r.err;
    EXPECT_EQ(r.err.find(PostgresServer::kSharedPassword), std::string::npos)
        << "a password in: " << r.err;
  }
  pg->drop_database("newer", nullptr);
}

TEST(StoreConfig, StoreAndDataDirTogetherAreAUsageError) {
  test::TempDir dir;
  const ProcessResult r = serve_with({"--data-dir", dir.str(), "--store", "sqlite:" + dir.str()});
  EXPECT_TRUE(r.status.exited) << r.status.describe();
  EXPECT_EQ(r.status.code, 2) << r.err;
  EXPECT_NE(r.err.find("--store after --data-dir: give one"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace sculpt::integration
