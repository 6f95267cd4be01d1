#include "support/postgres_fixture.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <libpq-fe.h>
#include <netinet/in.h>
#include <pwd.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <vector>

#include "support/ports.h"

namespace sculpt::test {

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

bool fail(std::string* error, std::string m) {
  if (error) *error = std::move(m);
  return false;
}

bool am_root() { return ::geteuid() == 0; }

// argv run as the postgres OS user when we are root (the PostgreSQL tools refuse root).
std::vector<std::string> as_postgres(std::vector<std::string> argv) {
  if (!am_root()) return argv;
  std::vector<std::string> out = {"runuser", "-u", "postgres", "--"};
  out.insert(out.end(), argv.begin(), argv.end());
  return out;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Runs argv in `cwd` with stdout and stderr to `log`, waiting at most `bound`; false with
// the exit status and the output in *error otherwise (the program is killed on timeout).
bool run(const std::vector<std::string>& argv, const std::string& cwd, const std::string& log,
         std::chrono::milliseconds bound, std::string* error) {
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const int out = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (out < 0) return fail(error, "cannot write " + log);
  const pid_t pid = ::fork();
  if (pid == 0) {
    // note: only async-signal-safe calls between fork and exec (the test has threads)
    if (::chdir(cwd.c_str()) != 0) _exit(126);
    ::dup2(out, 1);
    ::dup2(out, 2);
    ::execvp(args[0], args.data());
    _exit(127);
  }
  ::close(out);
  if (pid < 0) return fail(error, "fork failed");
  const auto deadline = std::chrono::steady_clock::now() + bound;
  int status = 0;
  for (;;) {
    const pid_t r = ::waitpid(pid, &status, WNOHANG);
    if (r == pid) break;
    if (std::chrono::steady_clock::now() > deadline) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      return fail(error, argv[am_root() ? 4 : 0] + " did not finish within " +
                             std::to_string(bound.count()) + " ms: " + read_file(log));
    }
    std::this_thread::sleep_for(10ms);
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return true;
  std::string cmd;
  for (const std::string& a : argv) cmd += (cmd.empty() ? "" : " ") + a;
  return fail(error, cmd + " failed (status " + std::to_string(status) + "): " + read_file(log));
}

// Hands `path` to the postgres OS user (when we are root).
bool give_to_postgres(const std::string& path, std::string* error) {
  if (!am_root()) return true;
  const passwd* pw = ::getpwnam("postgres");
  if (!pw) return fail(error, "no `postgres` OS user (is Debian's postgresql package installed?)");
  if (::chown(path.c_str(), pw->pw_uid, pw->pw_gid) != 0)
    return fail(error, "cannot hand " + path + " to the postgres user");
  return true;
}

std::string percent_encode(const std::string& s) {
  std::string out;
  for (const unsigned char c : s) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~') {
      out.push_back(static_cast<char>(c));
    } else {
      static const char* hex = "0123456789ABCDEF";
      out += '%';
      out += hex[c >> 4];
      out += hex[c & 15];
    }
  }
  return out;
}

std::string quoted_identifier(const std::string& name) {
  std::string out = "\"";
  for (const char c : name) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

}  // namespace

std::string PostgresServer::find_binaries(std::string* why) {
  if (const char* env = std::getenv("SCULPT_POSTGRES_BIN"); env && *env) {
    if (fs::exists(fs::path(env) / "initdb")) return env;
    if (why) *why = std::string("SCULPT_POSTGRES_BIN=") + env + " has no initdb";
    return {};
  }
  std::vector<std::string> found;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator("/usr/lib/postgresql", ec))
    if (fs::exists(e.path() / "bin" / "initdb")) found.push_back((e.path() / "bin").string());
  if (found.empty()) {
    if (why) {
      *why =
          "no PostgreSQL server binaries in /usr/lib/postgresql/*/bin (install Debian's "
          "`postgresql` package: scripts/install-deps.sh), or set SCULPT_POSTGRES_BIN; "
          "SCULPT_SKIP_POSTGRES=1 skips these tests";
    }
    return {};
  }
  // the newest version: the one with the highest number
  std::sort(found.begin(), found.end(), [](const std::string& a, const std::string& b) {
    return std::atoi(fs::path(a).parent_path().filename().c_str()) <
           std::atoi(fs::path(b).parent_path().filename().c_str());
  });
  return found.back();
}

PostgresServer* PostgresServer::shared(std::string* error) {
  static std::string failure;
  static const std::unique_ptr<PostgresServer> server = [] {
    PostgresOptions options;
    options.password = kSharedPassword;
    return start(options, &failure);
  }();
  if (!server && error) *error = failure;
  return server.get();
}

bool PostgresServer::skip_requested() {
  const char* env = std::getenv("SCULPT_SKIP_POSTGRES");
  return env && std::string(env) == "1";
}

std::unique_ptr<PostgresServer> PostgresServer::start(const PostgresOptions& options,
                                                      std::string* error) {
  std::unique_ptr<PostgresServer> s(new PostgresServer);
  s->options_ = options;
  s->bin_ = find_binaries(error);
  if (s->bin_.empty()) return nullptr;
  std::string pattern = (fs::temp_directory_path() / "sculpt-pg-XXXXXX").string();
  if (::mkdtemp(pattern.data()) == nullptr) {
    fail(error, "mkdtemp failed for " + pattern);
    return nullptr;
  }
  s->folder_ = pattern;
  if (!give_to_postgres(s->folder_, error)) return nullptr;
  if (!s->start_watchdog(error)) return nullptr;

  const std::string data = s->folder_ + "/data";
  std::vector<std::string> initdb = {
      s->bin_ + "/initdb", "-D", data, "-U", options.user, "-E", "UTF8", "--locale=C", "--no-sync"};
  if (options.password.empty()) {
    initdb.push_back("--auth=trust");
  } else {
    const std::string pwfile = s->folder_ + "/pwfile";
    std::ofstream(pwfile) << options.password << "\n";
    if (!give_to_postgres(pwfile, error)) return nullptr;
    initdb.insert(initdb.end(),
                  {"--auth-local=trust", "--auth-host=scram-sha-256", "--pwfile=" + pwfile});
  }
  if (!run(as_postgres(initdb), s->folder_, s->folder_ + "/initdb.out", 120s, error))
    return nullptr;
  // a port another process takes between the probe and the start: try another
  for (int attempt = 0; attempt < 3; ++attempt) {
    s->port_ = free_loopback_port();
    if (s->start_again(error)) return s;
  }
  return nullptr;
}

// note: the watchdog is `sh` reading a pipe whose write end only this process holds
// (close-on-exec, so no program the test runs inherits it): when this process ends, however
// it ends, the read returns and the script stops the server and removes the folder
bool PostgresServer::start_watchdog(std::string* error) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return fail(error, "pipe failed");
  const std::string runas = am_root() ? "runuser -u postgres -- " : "";
  const std::string script = "read -r _; " + runas + "'" + bin_ + "/pg_ctl' -D '" + folder_ +
                             "/data' -m immediate -w -t 60 stop >/dev/null 2>&1; rm -rf '" +
                             folder_ + "'";
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(fds[0], 0);  // dup2 clears close-on-exec on the copy
    ::setsid();         // not in the test's process group: a Ctrl+C of the test reaches it
                        // only through the pipe
    ::execl("/bin/sh", "sh", "-c", script.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  ::close(fds[0]);
  if (pid < 0) {
    ::close(fds[1]);
    return fail(error, "fork failed");
  }
  watchdog_pipe_ = fds[1];
  watchdog_pid_ = pid;
  return true;
}

PostgresServer::~PostgresServer() {
  if (watchdog_pipe_ < 0) {
    std::error_code ec;
    if (!folder_.empty()) fs::remove_all(folder_, ec);
    return;
  }
  ::close(watchdog_pipe_);  // the watchdog stops the server and removes the folder
  const auto deadline = std::chrono::steady_clock::now() + 70s;
  while (::waitpid(watchdog_pid_, nullptr, WNOHANG) == 0 &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(10ms);
  }
}

bool PostgresServer::pg_ctl(const std::string& action, const std::string& mode,
                            std::string* error) {
  std::vector<std::string> argv = {bin_ + "/pg_ctl", "-D", folder_ + "/data", "-w", "-t", "60"};
  if (action == "start") {
    argv.insert(argv.end(), {"-l", folder_ + "/server.log", "-o",
                             "-c listen_addresses=127.0.0.1 -c port=" + std::to_string(port_) +
                                 " -k " + folder_});
  } else {
    argv.insert(argv.end(), {"-m", mode});
  }
  argv.push_back(action);
  std::string why;
  if (run(as_postgres(argv), folder_, folder_ + "/pg_ctl.out", 90s, &why)) return true;
  return fail(error, why + "\nserver log: " + read_file(folder_ + "/server.log"));
}

bool PostgresServer::stop(std::string* error, bool immediate) {
  if (!running_) return true;
  if (!pg_ctl("stop", immediate ? "immediate" : "fast", error)) return false;
  running_ = false;
  return true;
}

bool PostgresServer::start_again(std::string* error) {
  if (running_) return true;
  if (!pg_ctl("start", "", error)) return false;
  running_ = true;
  return true;
}

std::string PostgresServer::uri(const std::string& database) const {
  return uri_with_password(database, options_.password);
}

std::string PostgresServer::uri_with_password(const std::string& database,
                                              const std::string& password) const {
  std::string u = "postgresql://" + percent_encode(options_.user);
  if (!password.empty()) u += ":" + percent_encode(password);
  return u + "@127.0.0.1:" + std::to_string(port_) + "/" + percent_encode(database);
}

bool PostgresServer::exec(const std::string& database, const std::string& sql, std::string* error) {
  const std::string conninfo = uri(database);
  PGconn* c = PQconnectdb(conninfo.c_str());
  if (PQstatus(c) != CONNECTION_OK) {
    std::string m = std::string("cannot connect to the test server: ") + PQerrorMessage(c);
    PQfinish(c);
    return fail(error, m);
  }
  PGresult* r = PQexec(c, sql.c_str());
  const ExecStatusType st = PQresultStatus(r);
  const bool ok = st == PGRES_COMMAND_OK || st == PGRES_TUPLES_OK;
  std::string m = ok ? "" : sql + ": " + PQresultErrorMessage(r);
  const char* state = ok ? nullptr : PQresultErrorField(r, PG_DIAG_SQLSTATE);
  const bool exists = state && std::string(state) == "42P04";  // duplicate_database
  PQclear(r);
  PQfinish(c);
  return ok || exists || fail(error, m);
}

bool PostgresServer::create_database(const std::string& name, std::string* error) {
  return exec("postgres", "CREATE DATABASE " + quoted_identifier(name), error);
}

bool PostgresServer::drop_database(const std::string& name, std::string* error) {
  return exec("postgres", "DROP DATABASE IF EXISTS " + quoted_identifier(name) + " WITH (FORCE)",
              error);
}

std::string PostgresServer::database_for(const std::string& location) {
  std::string name = "t_" + fs::path(location).filename().string();
  for (char& c : name) {
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  }
  return name.substr(0, 63);
}

}  // namespace sculpt::test
