#pragma once
// SessionRegistry: every live session of the server, the store they persist to, the
// thread pool their strands run on, and the ticker that flushes them (docs/server.md, "Module map":
// session/). net/ calls it; it never calls net/.

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "engine/errors.h"
#include "sculpt/v1/sculpt.pb.h"
#include "session/lease_keeper.h"
#include "session/session.h"
#include "session/session_metrics.h"
#include "session/thread_pool.h"
#include "store/session_store.h"
#include "telemetry/metrics.h"

namespace sculpt::session {

struct RegistryOptions {
  // Where the sessions are kept (store::SessionStore::open): a directory or sqlite:DIR (the
  // embedded SQLite store), or a postgresql:// URI (many replicas on one database).
  std::string store = "sculpt-data";
  // 0: one per core. The flushes of the event path never wait for the disk (the store's
  // writer thread does the fsyncs), so more threads than cores only add switches: 16
  // sculptors over 8 sessions on 2 cores had p99 67 ms with 2 threads against 109 ms with 8
  // (docs/load.md). The rare flushes that must see everything durable (a join, a leave,
  // GetSession, Export, shutdown, a due checkpoint) wait on their pool thread.
  std::size_t threads = 0;
  double tick_hz = 60.0;  // a busy session flushes at least this often
  std::size_t max_sessions = 64;
  std::size_t max_upload_bytes = std::size_t{64} << 20;
  std::size_t max_name_bytes = 256;
  // A session with no participant or viewer and no join, leave, GetSession or Export for this
  // long is flushed and dropped from memory; it stays listed and comes back on demand
  // (find()). Zero: never. No checkpoint is taken for it: one off the --checkpoint-every rule
  // would make the session's mesh depend on when it sat idle, which no replay of its events
  // could reproduce; the reload replays at most checkpoint_every events, as a restart does.
  Clock::duration idle_unload{0};
  // The memory budget of every session together (session/memory_budget.h): new sessions
  // and dabs that could refine past it are refused. 0: three quarters of the machine's memory.
  std::uint64_t max_memory_bytes = 0;
  // A replica of a cluster (docs/cluster.md) when ownership.replica_id is set: it serves a
  // session only under its lease, loads sessions when asked for them (none at open()),
  // hands them over on request, releases them after idle_unload, and lists the store's.
  OwnershipOptions ownership;
  SessionOptions session;
};

// What lookup() found: the live session, or why there is none.
struct Lookup {
  std::shared_ptr<Session> session;
  engine::Status status;      // NOT_FOUND, UNAVAILABLE (served elsewhere, store down, stopping)
  std::string owner_address;  // UNAVAILABLE because another replica serves it: its address
};

class SessionRegistry {
 public:
  // Opens the store at options.store and restores every open session in it (a replica of a
  // cluster restores none: it loads them on demand). Null with *error set when the store
  // cannot be opened or a session cannot be restored.
  static std::unique_ptr<SessionRegistry> open(const RegistryOptions& options,
                                               telemetry::Registry* metrics, std::string* error);
  // The same on a store already open (options.store is not used): the tests' fault injection.
  static std::unique_ptr<SessionRegistry> open(const RegistryOptions& options,
                                               std::unique_ptr<store::SessionStore> store,
                                               telemetry::Registry* metrics, std::string* error);
  ~SessionRegistry();  // shutdown() if not done

  // CreateSession: validates the name and base (a primitive spec, or an upload within the
  // size and face limits), makes the session's keys (session/keys.h), builds the mesh and
  // stores it with the keys' hashes. `out` carries the keys themselves (editor_key,
  // viewer_key): the only time they are shown. Changes nothing on error.
  engine::Status create(const v1::CreateSessionRequest& request, v1::SessionInfo* out);
  // DeleteSession: the session leaves the registry at once (find() no longer gives it), its
  // streams end with NOT_FOUND "session ... was deleted", and once nothing of it is in flight
  // it is deleted from the store (an unloaded session is reloaded for it first). `done` runs with
  // the outcome, on a pool thread (at once, with NOT_FOUND, for an unknown id).
  void remove(const std::string& id, std::function<void(engine::Status)> done);
  // The same off the caller's thread: on the registry's one creation thread, so that
  // building and encoding a big base (icosphere:8 takes seconds) holds up neither the
  // caller (an HTTP io thread, a gRPC callback) nor the sessions' pool; creations run one
  // at a time, in order. `done` runs there with create()'s status and reply.
  void create_async(v1::CreateSessionRequest request,
                    std::function<void(engine::Status, v1::SessionInfo)> done);
  // Creations posted and not yet finished. shutdown() answers them with UNAVAILABLE at once
  // (they then store nothing, or remove what they stored), but their build runs on: a stop
  // bounded in time exits without waiting for it (nothing of it was acknowledged).
  std::size_t creations_in_flight() const;
  // The live session `id`, reloaded from the store first when it was unloaded (idle_unload):
  // that replays its log since the last checkpoint on the caller's thread, one reload at a
  // time. Null for an unknown id, while shutting down, or when the reload fails (logged).
  std::shared_ptr<Session> find(const std::string& id) { return lookup(id).session; }
  // find() with the reason when there is no session. A replica of a cluster takes the
  // session's lease first (LeaseKeeper::acquire): UNAVAILABLE, with the owner's address,
  // while another replica serves it.
  Lookup lookup(const std::string& id);
  // Every session, loaded or not (an unloaded one by the summary it had when unloaded).
  std::vector<SessionSummary> list() const;
  std::size_t size() const;
  bool accepting() const { return !stopping_; }
  // Some session's store writes fail now (Session::store_failing): /healthz says so.
  bool store_failing() const;
  const MemoryBudget& memory() const { return memory_; }

  // Flushes every session (no checkpoint: Session::shutdown) and closes every stream with
  // UNAVAILABLE; returns when every session has done so (a replica then releases their
  // leases, so another replica takes them over at once). Further calls do nothing.
  void shutdown();

 private:
  explicit SessionRegistry(const RegistryOptions& options, telemetry::Registry* metrics);
  void run_ticker();
  // `visit` on every live session, under mutex_ (the /metrics gauges)
  template <class Visit>
  void for_each_session(Visit visit) const {
    std::lock_guard lock(mutex_);
    for (const auto& entry : sessions_) visit(*entry.second);
  }
  // The ticker's idle check: unloads every session idle for options_.idle_unload.
  void unload_idle();
  // A replica's holdings that must end (LeaseKeeper::ending) and its sessions that stopped
  // serving by themselves (Session::lost): out of the registry, streams ended, released.
  void end_holdings();
  void end_holding(const std::shared_ptr<Session>& session, const std::string& why, bool release);
  bool replica() const { return keeper_ != nullptr; }
  engine::Status build_base(const v1::BaseMesh& base, engine::TriMesh& out) const;

  RegistryOptions options_;  // session.tick_period filled from tick_hz, session.memory set
  MemoryBudget memory_;
  std::unique_ptr<SessionMetrics> metrics_;
  std::unique_ptr<store::SessionStore> store_;
  std::unique_ptr<LeaseKeeper> keeper_;  // a replica of a cluster only
  ThreadPool pool_;
  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<Session>> sessions_;
  std::map<std::string, SessionSummary> unloaded_;  // in the store only (idle_unload)
  // A session's load lock: held across its unload and its reload, so a reload never reads
  // the store before the unloaded session's last flush is in it. Striped by the id's hash,
  // so that sessions load side by side (a replica taking over a dead one's sessions loads
  // them at once) and asking for any number of ids costs no memory; taken before mutex_,
  // never inside it.
  std::mutex& load_lock(const std::string& id) {
    return load_locks_[std::hash<std::string>{}(id) % load_locks_.size()];
  }
  std::array<std::mutex, 64> load_locks_;
  std::atomic<bool> stopping_{false};
  std::mutex ticker_mutex_;
  std::condition_variable ticker_wake_;
  std::thread ticker_;
  // note: last, so destroyed first: it finishes the creations queued while the rest is alive
  // A creation posted to creator_ and its caller, answered once: by the creation, or by a
  // shutdown() that came first.
  struct PendingCreation {
    std::function<void(engine::Status, v1::SessionInfo)> done;
    bool answered = false;  // creations_mutex_
  };
  void answer(PendingCreation& pending, engine::Status status, v1::SessionInfo info);
  mutable std::mutex creations_mutex_;
  std::vector<std::shared_ptr<PendingCreation>> creations_;  // not yet finished
  ThreadPool creator_{1};
};

}  // namespace sculpt::session
