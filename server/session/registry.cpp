#include "session/registry.h"

#include <unistd.h>

#include <chrono>
#include <future>
#include <random>

#include "adapter/base_mesh.h"
#include "codec/mesh_codec.h"
#include "engine/mesh/mesh_io.h"
#include "telemetry/log.h"

namespace sculpt::session {
namespace {

using telemetry::Level;
using telemetry::log;

std::size_t pool_threads(std::size_t requested) {
  if (requested > 0) return requested;
  return std::max(1u, std::thread::hardware_concurrency());
}

std::uint64_t memory_limit(std::uint64_t requested) {
  if (requested > 0) return requested;
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  if (pages <= 0 || page <= 0) return 0;  // unknown: no limit
  return static_cast<std::uint64_t>(pages) * static_cast<std::uint64_t>(page) / 4 * 3;
}

// 16 characters of [A-Za-z0-9]: 95 bits, unguessable enough to share as a link.
std::string new_session_id() {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789";
  thread_local std::mt19937_64 rng{std::random_device{}()};
  std::uniform_int_distribution<int> pick(0, 61);
  std::string id(16, 'x');
  for (char& c : id) c = kAlphabet[pick(rng)];
  return id;
}

}  // namespace

SessionRegistry::SessionRegistry(const RegistryOptions& options, telemetry::Registry* metrics)
    : options_(options),
      memory_(memory_limit(options.max_memory_bytes)),
      metrics_(metrics ? std::make_unique<SessionMetrics>(*metrics) : nullptr),
      pool_(pool_threads(options.threads)) {
  options_.session.tick_period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / std::max(options_.tick_hz, 1.0)));
  options_.max_memory_bytes = memory_.max_bytes();
  options_.session.memory = &memory_;
  if (metrics) {
    metrics->gauge_fn("sculpt_sessions", "Live sessions",
                      [this] { return static_cast<double>(size()); });
    metrics->gauge_fn("sculpt_memory_estimate_bytes",
                      "The sessions' memory estimate that --max-memory bounds",
                      [this] { return static_cast<double>(memory_.used_bytes()); });
    metrics->gauge_fn("sculpt_memory_budget_bytes", "--max-memory (0: no limit)",
                      [this] { return static_cast<double>(memory_.max_bytes()); });
    // overload (docs/server.md, "Overload"): one figure over every session, naming none
    metrics->gauge_fn(
        "sculpt_session_lag_seconds",
        "The largest lag of any session: how long its oldest applied and "
        "unpublished dab has waited (0: every session is up to date)",
        [this] {
          double lag = 0.0;
          for_each_session([&](const Session& s) { lag = std::max(lag, s.lag_seconds()); });
          return lag;
        });
    metrics->gauge_fn("sculpt_session_effective_tick_hz",
                      "The lowest effective tick rate of any session: below --tick-hz while a "
                      "session that fell behind coalesces more dabs per flush",
                      [this] {
                        Clock::duration longest = options_.session.tick_period;
                        for_each_session([&](const Session& s) {
                          longest = std::max(longest, s.effective_tick());
                        });
                        return 1.0 / std::chrono::duration<double>(longest).count();
                      });
    metrics->gauge_fn(
        "sculpt_sessions_busy",
        "Sessions whose participants are told the server is busy (Presence.server_busy)", [this] {
          double busy = 0.0;
          for_each_session([&](const Session& s) { busy += s.busy() ? 1.0 : 0.0; });
          return busy;
        });
  }
}

std::unique_ptr<SessionRegistry> SessionRegistry::open(const RegistryOptions& options,
                                                       telemetry::Registry* metrics,
                                                       std::string* error) {
  std::unique_ptr<store::SessionStore> store = store::SessionStore::open(options.store, error);
  if (!store) return nullptr;
  return open(options, std::move(store), metrics, error);
}

std::unique_ptr<SessionRegistry> SessionRegistry::open(const RegistryOptions& options,
                                                       std::unique_ptr<store::SessionStore> store,
                                                       telemetry::Registry* metrics,
                                                       std::string* error) {
  std::unique_ptr<SessionRegistry> r(new SessionRegistry(options, metrics));
  r->store_ = std::move(store);
  if (options.ownership.enabled()) {
    // note: a replica restores nothing; a session loads where the proxy sends its clients
    r->keeper_ = std::make_unique<LeaseKeeper>(*r->store_, options.ownership, metrics);
    r->ticker_ = std::thread([raw = r.get()] { raw->run_ticker(); });
    return r;
  }
  std::vector<store::SessionInfo> stored;
  if (store::Status s = r->store_->list_sessions(&stored); !s) {
    if (error) *error = s.message();
    return nullptr;
  }
  for (const store::SessionInfo& info : stored) {
    if (info.closed) continue;
    std::shared_ptr<Session> session;
    if (engine::Status s = Session::restore(info.id, *r->store_, r->pool_, r->options_.session,
                                            r->metrics_.get(), &session);
        !s) {
      if (error) *error = "cannot restore session " + info.id + ": " + s.message();
      return nullptr;
    }
    r->sessions_[info.id] = std::move(session);
  }
  r->ticker_ = std::thread([raw = r.get()] { raw->run_ticker(); });
  return r;
}

SessionRegistry::~SessionRegistry() {
  shutdown();
  if (ticker_.joinable()) ticker_.join();
}

engine::Status SessionRegistry::build_base(const v1::BaseMesh& base, engine::TriMesh& out) const {
  const std::size_t max_faces = options_.session.max_session_faces;
  engine::MeshLimits limits;
  limits.max_input_faces = max_faces;
  limits.max_file_bytes = options_.max_upload_bytes;
  switch (base.source_case()) {
    case v1::BaseMesh::kPrimitive:
      return adapter::build_primitive_mesh(base.primitive(), max_faces, out);
    case v1::BaseMesh::kUpload: {
      const v1::UploadedMesh& up = base.upload();
      if (up.data().size() > options_.max_upload_bytes)
        return engine::resource_exhausted("upload of " + std::to_string(up.data().size()) +
                                          " bytes is above the limit of " +
                                          std::to_string(options_.max_upload_bytes));
      switch (up.format()) {
        case v1::UploadedMesh::FORMAT_OBJ:
          return engine::read_mesh_data(up.data(), engine::MeshFormat::kObj, "upload", out, limits);
        case v1::UploadedMesh::FORMAT_PLY:
          return engine::read_mesh_data(up.data(), engine::MeshFormat::kPly, "upload", out, limits);
        case v1::UploadedMesh::FORMAT_DRACO: {
          std::vector<float> positions;
          std::vector<std::uint32_t> indices;
          std::string error;
          if (!codec::decode_mesh(up.data(), positions, indices, max_faces, &error))
            return engine::invalid_argument("upload: " + error);
          return engine::build_mesh(positions, indices, "upload", out, limits);
        }
        case v1::UploadedMesh::FORMAT_GLB:
          return engine::invalid_argument(
              "a .glb upload is not read by the server: convert it to PLY or OBJ (the page "
              "does)");
        default:
          return engine::invalid_argument("upload format must be OBJ, PLY or DRACO, got " +
                                          std::to_string(up.format()));
      }
    }
    case v1::BaseMesh::SOURCE_NOT_SET:
      break;
  }
  return engine::invalid_argument("base must be a primitive spec or an upload");
}

engine::Status SessionRegistry::create(const v1::CreateSessionRequest& request,
                                       v1::SessionInfo* out) {
  if (stopping_) return engine::unavailable("server shutting down");
  if (request.name().empty() || request.name().size() > options_.max_name_bytes)
    return engine::invalid_argument("session name must be 1.." +
                                    std::to_string(options_.max_name_bytes) + " bytes, got " +
                                    std::to_string(request.name().size()));
  if (size() >= options_.max_sessions)
    return engine::resource_exhausted("the server holds its maximum of " +
                                      std::to_string(options_.max_sessions) + " sessions");
  engine::TriMesh base;
  if (engine::Status s = build_base(request.base(), base); !s) return s;
  // note: a stop that came during the build was answered already (shutdown()): store nothing
  if (stopping_) return engine::unavailable("server shutting down");
  if (const std::uint64_t need = MemoryBudget::session_bytes(base.n_faces(), 0, 0);
      !memory_.fits(need))
    return engine::resource_exhausted(
        "the server's memory budget (--max-memory " + std::to_string(memory_.max_bytes()) +
        " bytes) leaves no room for a session of " + std::to_string(base.n_faces()) +
        " faces (about " + std::to_string(need) + " bytes; " +
        std::to_string(memory_.used_bytes()) + " are estimated in use)");
  SessionKeys keys;
  if (engine::Status s = new_session_keys(&keys); !s) return s;
  std::shared_ptr<Session> session;
  const std::string id = new_session_id();
  if (engine::Status s =
          Session::create(id, request.name(), std::move(base), hash_keys(keys), *store_, pool_,
                          options_.session, metrics_.get(), &session);
      !s)
    return s;
  if (replica()) {
    // note: the creator does not keep it: its clients' proxy route picks the replica that
    // takes its lease when they join (docs/cluster.md)
    const SessionSummary summary = session->summary();
    std::promise<void> closed;
    session->shutdown([&closed] { closed.set_value(); });
    closed.get_future().wait();
    *out = to_session_info(summary);
    out->set_editor_key(std::move(keys.editor));
    out->set_viewer_key(std::move(keys.viewer));
    log(Level::kInfo, "session created", {{"session", id}, {"faces", summary.faces}});
    return engine::Status::ok();
  }
  {
    std::lock_guard lock(mutex_);
    if (stopping_) {
      store_->delete_session(id);
      return engine::unavailable("server shutting down");
    }
    if (sessions_.size() + unloaded_.size() >= options_.max_sessions) {
      store_->delete_session(id);
      return engine::resource_exhausted("the server holds its maximum of " +
                                        std::to_string(options_.max_sessions) + " sessions");
    }
    sessions_[id] = session;
  }
  const SessionSummary s = session->summary();
  *out = to_session_info(s);
  out->set_editor_key(std::move(keys.editor));
  out->set_viewer_key(std::move(keys.viewer));
  log(Level::kInfo, "session created", {{"session", id}, {"faces", s.faces}});
  return engine::Status::ok();
}

void SessionRegistry::remove(const std::string& id, std::function<void(engine::Status)> done) {
  // note: an unloaded session is reloaded first, so that it ends like a loaded one
  std::shared_ptr<Session> session = find(id);
  if (session) {
    std::lock_guard lock(mutex_);
    sessions_.erase(id);
    unloaded_.erase(id);
  }
  if (!session) return done(engine::not_found("no session '" + engine::quote_text(id) + "'"));
  // note: the store row goes only once the session's strand has flushed and stopped writing,
  // so no append of it can reach the store after the delete
  session->end_deleted([this, id, epoch = session->lease_epoch(), done = std::move(done)] {
    const store::Status s = store_->delete_session(id);
    if (keeper_) keeper_->release(id, epoch, /*in_store=*/false);
    if (s) log(Level::kInfo, "session deleted", {{"session", id}});
    done(s ? engine::Status::ok()
           : engine::internal_error("deleting session " + id + ": " + s.message()));
  });
}

void SessionRegistry::create_async(v1::CreateSessionRequest request,
                                   std::function<void(engine::Status, v1::SessionInfo)> done) {
  auto pending = std::make_shared<PendingCreation>();
  pending->done = std::move(done);
  {
    std::lock_guard lock(creations_mutex_);
    creations_.push_back(pending);
  }
  creator_.post([this, request = std::move(request), pending] {
    v1::SessionInfo info;
    engine::Status s = create(request, &info);
    answer(*pending, std::move(s), std::move(info));
    std::lock_guard lock(creations_mutex_);
    std::erase(creations_, pending);
  });
}

void SessionRegistry::answer(PendingCreation& pending, engine::Status status,
                             v1::SessionInfo info) {
  {
    std::lock_guard lock(creations_mutex_);
    if (pending.answered) return;
    pending.answered = true;
  }
  pending.done(std::move(status), std::move(info));
}

std::size_t SessionRegistry::creations_in_flight() const {
  std::lock_guard lock(creations_mutex_);
  return creations_.size();
}

Lookup SessionRegistry::lookup(const std::string& id) {
  const auto unknown = [&] {
    return Lookup{nullptr, engine::not_found("no session '" + engine::quote_text(id) + "'"), {}};
  };
  // a replica may load any session of the store; one process only those it unloaded
  const auto loaded = [&]() -> std::pair<std::shared_ptr<Session>, bool> {
    std::lock_guard lock(mutex_);
    const auto it = sessions_.find(id);
    if (it != sessions_.end() && !it->second->lost()) return {it->second, false};
    return {nullptr, replica() || unloaded_.count(id) > 0};
  };
  if (auto [session, loadable] = loaded(); session || !loadable)
    return session ? Lookup{session, {}, {}} : unknown();
  if (replica() && !store::is_valid_id(id)) return unknown();
  std::lock_guard load(load_lock(id));
  // note: another caller may have reloaded it meanwhile
  if (auto [session, loadable] = loaded(); session || !loadable)
    return session ? Lookup{session, {}, {}} : unknown();
  if (stopping_) return {nullptr, engine::unavailable("server shutting down"), {}};
  const auto t0 = Clock::now();
  std::int64_t epoch = 0;
  if (replica()) {
    {
      std::lock_guard lock(mutex_);
      if (sessions_.size() >= options_.max_sessions)
        return {nullptr,
                engine::unavailable("this replica serves its maximum of " +
                                    std::to_string(options_.max_sessions) + " sessions"),
                {}};
    }
    std::string owner_address;
    if (engine::Status s = keeper_->acquire(id, &epoch, &owner_address); !s)
      return {nullptr, std::move(s), std::move(owner_address)};
  }
  std::shared_ptr<Session> session;
  if (engine::Status s =
          Session::restore(id, *store_, pool_, options_.session, metrics_.get(), &session, epoch);
      !s) {
    log(Level::kError, "session reload failed", {{"session", id}, {"error", s.message()}});
    if (replica()) keeper_->release(id, epoch);
    if (s.code() == engine::ErrorCode::kNotFound) return unknown();
    return {
        nullptr, engine::unavailable("session " + id + " could not be loaded: " + s.message()), {}};
  }
  {
    std::lock_guard lock(mutex_);
    unloaded_.erase(id);
    sessions_[id] = session;
  }
  log(Level::kInfo, replica() ? "session loaded" : "session reloaded",
      {{"session", id},
       {"seq", session->summary().seq},
       {"epoch", epoch},
       {"ms", seconds_since(t0) * 1e3}});
  if (metrics_ && replica()) metrics_->session_load_seconds.observe(seconds_since(t0));
  return {session, {}, {}};
}

void SessionRegistry::end_holdings() {
  std::vector<std::pair<std::shared_ptr<Session>, EndingLease>> ending;
  {
    std::lock_guard lock(mutex_);
    for (EndingLease& e : keeper_->ending()) {
      const auto it = sessions_.find(e.session_id);
      if (it == sessions_.end() || it->second->lease_epoch() != e.epoch) {
        keeper_->release(e.session_id, e.epoch, e.release);
        continue;
      }
      ending.emplace_back(it->second, std::move(e));
    }
    for (const auto& [id, s] : sessions_)
      if (s->lost())
        ending.emplace_back(s, EndingLease{id, s->lease_epoch(), "store refused", true});
  }
  for (const auto& [session, e] : ending) end_holding(session, e.why, e.release);
}

void SessionRegistry::end_holding(const std::shared_ptr<Session>& session, const std::string& why,
                                  bool release) {
  {
    std::lock_guard lock(mutex_);
    const auto it = sessions_.find(session->id());
    if (it == sessions_.end() || it->second != session) return;  // ended already
    sessions_.erase(it);
  }
  log(Level::kInfo, "session leaves this replica", {{"session", session->id()}, {"why", why}});
  // note: the lease goes once the flush is in the store, so the next owner reads it all
  session->end_serving(engine::unavailable("session " + session->id() +
                                           " moves to another replica (" + why + "); reconnect"),
                       [this, id = session->id(), epoch = session->lease_epoch(), release] {
                         keeper_->release(id, epoch, release);
                       });
}

void SessionRegistry::unload_idle() {
  std::vector<std::shared_ptr<Session>> candidates;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, s] : sessions_) candidates.push_back(s);
  }
  for (const auto& s : candidates) {
    if (stopping_) return;
    std::unique_lock load(load_lock(s->id()), std::try_to_lock);
    if (!load) continue;  // a reload is running: next tick
    if (!s->begin_unload(options_.idle_unload)) continue;
    {
      std::lock_guard lock(mutex_);
      sessions_.erase(s->id());
      if (!replica()) unloaded_[s->id()] = s->summary();
    }
    // the log complete in the store before any reload reads it
    std::promise<void> flushed;
    s->shutdown([&flushed] { flushed.set_value(); });
    flushed.get_future().wait();
    if (replica()) keeper_->release(s->id(), s->lease_epoch());
    log(Level::kInfo, "session unloaded", {{"session", s->id()}, {"seq", s->summary().seq}});
  }
}

std::vector<SessionSummary> SessionRegistry::list() const {
  std::vector<SessionSummary> all;
  if (replica()) {
    // note: the store's list: every session of the cluster, those served here live
    std::vector<store::SessionInfo> stored;
    if (store::Status s = store_->list_sessions(&stored); !s)
      log(Level::kWarn, "listing the store's sessions failed", {{"error", s.message()}});
    std::lock_guard lock(mutex_);
    for (const store::SessionInfo& info : stored) {
      if (info.closed) continue;
      if (const auto it = sessions_.find(info.id); it != sessions_.end()) {
        all.push_back(it->second->summary());
        continue;
      }
      SessionSummary s;
      s.id = info.id;
      s.name = info.name;
      s.created_at_ms = info.created_at_ms;
      s.seq = static_cast<std::uint64_t>(info.last_seq);
      all.push_back(std::move(s));
    }
    return all;
  }
  std::lock_guard lock(mutex_);
  for (const auto& [id, s] : sessions_) all.push_back(s->summary());
  for (const auto& [id, s] : unloaded_) all.push_back(s);
  std::sort(all.begin(), all.end(), [](const SessionSummary& a, const SessionSummary& b) {
    return a.created_at_ms != b.created_at_ms ? a.created_at_ms < b.created_at_ms : a.id < b.id;
  });
  return all;
}

bool SessionRegistry::store_failing() const {
  std::lock_guard lock(mutex_);
  for (const auto& [id, s] : sessions_)
    if (s->store_failing()) return true;
  return false;
}

std::size_t SessionRegistry::size() const {
  std::lock_guard lock(mutex_);
  return sessions_.size() + unloaded_.size();
}

void SessionRegistry::run_ticker() {
  const auto period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / std::max(options_.tick_hz, 1.0)));
  auto next = Clock::now() + period;
  std::unique_lock lock(ticker_mutex_);
  while (!stopping_) {
    ticker_wake_.wait_until(lock, next, [&] { return stopping_.load(); });
    if (stopping_) break;
    next += period;
    if (next < Clock::now()) next = Clock::now() + period;  // fell behind: do not burst
    std::vector<std::shared_ptr<Session>> all;
    {
      std::lock_guard sessions_lock(mutex_);
      for (const auto& [id, s] : sessions_) all.push_back(s);
    }
    for (const auto& s : all) s->tick();
    if (replica()) end_holdings();
    if (options_.idle_unload > Clock::duration::zero()) {
      lock.unlock();  // note: shutdown() must not wait for an unload's flush behind this lock
      unload_idle();
      lock.lock();
    }
  }
}

void SessionRegistry::shutdown() {
  if (stopping_.exchange(true)) return;
  { std::lock_guard lock(ticker_mutex_); }
  ticker_wake_.notify_all();
  // note: a creation's build takes seconds (icosphere:8): its caller hears now, and the
  // creation stores nothing once it sees the stop
  std::vector<std::shared_ptr<PendingCreation>> creations;
  {
    std::lock_guard lock(creations_mutex_);
    creations = creations_;
  }
  for (const auto& c : creations)
    answer(*c, engine::unavailable("server shutting down; the session was not created"), {});
  std::vector<std::shared_ptr<Session>> all;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, s] : sessions_) all.push_back(s);
  }
  std::vector<std::future<void>> done;
  for (const auto& s : all) {
    auto promise = std::make_shared<std::promise<void>>();
    done.push_back(promise->get_future());
    s->shutdown([promise] { promise->set_value(); });
  }
  for (auto& f : done) f.wait();
  // note: released, so another replica takes them at once rather than after the ttl
  if (replica())
    for (const auto& s : all) keeper_->release(s->id(), s->lease_epoch());
  log(Level::kInfo, "sessions flushed", {{"sessions", all.size()}});
}

}  // namespace sculpt::session
