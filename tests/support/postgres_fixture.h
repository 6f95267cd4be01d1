#pragma once
// PostgresServer: a PostgreSQL server of the test's own, in a temp folder, on a free
// loopback port: initdb + pg_ctl of Debian's `postgresql` package (scripts/install-deps.sh),
// no system service touched. Shared by the store's tests (tests/unit/store/) and the
// cluster's integration tests: start one per test binary run (it takes a few seconds) and
// give each test a database of its own (create_database / drop_database).
//
//   std::string error;
//   auto pg = PostgresServer::start({.password = "pw"}, &error);   // null: error says why
//   pg->create_database("t1", &error);
//   auto store = PostgresStore::open(pg->uri("t1"), &error);
//   pg->stop(&error); ... pg->start_again(&error);                 // a restart, same port
//
// As root (CI), the PostgreSQL binaries run as the `postgres` OS user through runuser
// (initdb, pg_ctl and postgres refuse root), and the folder is handed to that user. Every
// wait is bounded (initdb 120 s, pg_ctl start and stop 60 s). The server is a daemon
// (pg_ctl), so it is not the test's child: a watchdog process, started with it, waits for
// the test process to end (the end of a pipe only the test holds) and then stops the
// server (immediate mode) and removes the folder. So the destructor, a crash and a
// SIGKILL of the test all leave nothing behind.
//
// Binaries: $SCULPT_POSTGRES_BIN, else the newest /usr/lib/postgresql/*/bin. When none is
// installed, tests fail with find_binaries()'s message, unless SCULPT_SKIP_POSTGRES=1
// (skip_requested()) says to skip them.

#include <memory>
#include <string>

namespace sculpt::test {

struct PostgresOptions {
  std::string user = "sculpt";  // the superuser initdb makes
  std::string password;         // empty: trust; else scram-sha-256 on TCP, this password
};

class PostgresServer {
 public:
  // The folder holding initdb and pg_ctl; empty with *why (when non-null) set to a
  // sentence naming what was looked for and the package to install.
  static std::string find_binaries(std::string* why);
  // SCULPT_SKIP_POSTGRES=1 in the environment: the PostgreSQL tests are skipped.
  static bool skip_requested();

  // One server for the whole test binary run (password kSharedPassword), started at the
  // first call, stopped when the process ends; the same failure on every later call.
  static PostgresServer* shared(std::string* error);
  static constexpr const char* kSharedPassword = "sculpt-test-s3cret";

  // initdb into a fresh temp folder and start on a free 127.0.0.1 port. Null with *error
  // (when non-null) set, with the tool's output, on failure.
  static std::unique_ptr<PostgresServer> start(const PostgresOptions& options, std::string* error);
  ~PostgresServer();
  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;

  // pg_ctl stop (fast mode: sessions ended, transactions rolled back, clean shutdown) or,
  // with immediate, like a crash; waits until it is down.
  bool stop(std::string* error, bool immediate = false);
  // Starts the stopped server again on the same port and data.
  bool start_again(std::string* error);
  bool running() const { return running_; }

  int port() const { return port_; }
  const std::string& user() const { return options_.user; }
  const std::string& password() const { return options_.password; }
  // postgresql://USER[:PASSWORD]@127.0.0.1:PORT/DATABASE, with this server's password.
  std::string uri(const std::string& database) const;
  // The same with another password (a refused one, for the tests of bad configuration).
  std::string uri_with_password(const std::string& database, const std::string& password) const;

  // CREATE DATABASE; ok when it exists already (a forked child may ask again).
  bool create_database(const std::string& name, std::string* error);
  // DROP DATABASE ... WITH (FORCE): its connections are ended; ok when it does not exist.
  bool drop_database(const std::string& name, std::string* error);
  // Runs `sql` in `database` as the superuser (to plant what a test needs).
  bool exec(const std::string& database, const std::string& sql, std::string* error);

  // A database name for a test's location (a temp folder path): "t_" and its last
  // component, lowercased, other characters '_'.
  static std::string database_for(const std::string& location);

 private:
  PostgresServer() = default;
  bool pg_ctl(const std::string& action, const std::string& mode, std::string* error);
  bool start_watchdog(std::string* error);

  PostgresOptions options_;
  std::string bin_;     // initdb, pg_ctl
  std::string folder_;  // data/, the socket, the log
  int port_ = 0;
  bool running_ = false;
  int watchdog_pipe_ = -1;  // its write end: closed, the watchdog cleans up
  int watchdog_pid_ = -1;
};

}  // namespace sculpt::test
