#include "session/session.h"

#include <algorithm>
#include <cmath>
#include <future>

#include "adapter/events.h"
#include "codec/mesh_codec.h"
#include "engine/mesh/mesh_io.h"
#include "telemetry/log.h"

namespace sculpt::session {
namespace {

using telemetry::Level;
using telemetry::log;

constexpr std::size_t kMaxRemovalsKept = 4096;  // older removals: a resume gets a snapshot

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

bool finite(const v1::Vec3& v) {
  return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z());
}

constexpr const char* kBaseKind = "mesh";  // the base is stored as exact mesh bytes

}  // namespace

int grpc_code(engine::ErrorCode code) {
  switch (code) {
    case engine::ErrorCode::kOk:
      return 0;
    case engine::ErrorCode::kInvalidArgument:
      return 3;
    case engine::ErrorCode::kNotFound:
      return 5;
    case engine::ErrorCode::kResourceExhausted:
      return 8;
    case engine::ErrorCode::kFailedPrecondition:
      return 9;
    case engine::ErrorCode::kInternal:
      return 13;
    case engine::ErrorCode::kUnavailable:
      return 14;
  }
  return 2;  // UNKNOWN
}

// --- Participant ------------------------------------------------------------------------

Participant::Participant(std::uint32_t id, std::string display_name, bool viewer,
                         double events_per_second, telemetry::Gauge* pending_bytes)
    : id_(id),
      display_name_(std::move(display_name)),
      viewer_(viewer),
      outbox_(OutboxLimits{}, pending_bytes),
      rate_(events_per_second),
      tokens_(events_per_second),
      last_refill_(Clock::now()) {}

bool Participant::take_token(Clock::time_point now) {
  const double elapsed = std::chrono::duration<double>(now - last_refill_).count();
  last_refill_ = now;
  tokens_ = std::min(rate_, tokens_ + elapsed * rate_);
  if (tokens_ < 1.0) return false;
  tokens_ -= 1.0;
  return true;
}

// --- construction -------------------------------------------------------------------------

Session::Session(std::string id, std::string name, std::int64_t created_at_ms,
                 store::SessionStore& store, ThreadPool& pool, const SessionOptions& options,
                 SessionMetrics* metrics)
    : id_(std::move(id)),
      name_(std::move(name)),
      created_at_ms_(created_at_ms),
      store_(store),
      options_(options),
      metrics_(metrics),
      pool_(pool),
      strand_(Strand::create(pool)) {
  summary_.id = id_;
  summary_.name = name_;
  summary_.created_at_ms = created_at_ms_;
}

Session::~Session() = default;

namespace {

engine::SculptorOptions sculptor_options(const SessionOptions& o) {
  engine::SculptorOptions s;
  s.max_faces = o.max_faces;
  return s;
}

engine::Status from_store(const store::Status& s) {
  switch (s.code()) {
    case store::StoreCode::kOk:
      return engine::Status::ok();
    case store::StoreCode::kInvalidArgument:
      return engine::invalid_argument(s.message());
    case store::StoreCode::kNotFound:
      return engine::not_found(s.message());
    case store::StoreCode::kResourceExhausted:
      return engine::resource_exhausted(s.message());
    case store::StoreCode::kAlreadyExists:
    case store::StoreCode::kFailedPrecondition:
    case store::StoreCode::kInternal:
      break;
  }
  return engine::internal_error(s.message());
}

// The mesh a session continues on: rebuilt from the bytes it stored, so that a restart
// from those bytes gives the same AdaptiveMesh, handle for handle.
engine::Status mesh_from_bytes(std::string_view bytes, std::size_t max_faces,
                               std::optional<engine::Sculptor>& out, const SessionOptions& o) {
  engine::TriMesh mesh;
  engine::MeshLimits limits;
  limits.max_faces = std::max<std::size_t>(max_faces, 1);
  if (engine::Status s = engine::decode_mesh_snapshot(bytes, mesh, limits); !s) return s;
  out.emplace(engine::AdaptiveMesh(std::move(mesh)), sculptor_options(o));
  return engine::Status::ok();
}

codec::QuantizationGrid grid_for(const engine::AdaptiveMesh& mesh, const SessionOptions& o) {
  const engine::Aabb box = mesh.chunks().bounds();
  const float lo[3] = {box.min[0], box.min[1], box.min[2]};
  const float hi[3] = {box.max[0], box.max[1], box.max[2]};
  return codec::grid_for_bounds(lo, hi, 2.0f, 1e-3f, o.position_bits, o.normal_bits);
}

}  // namespace

engine::Status Session::create(const std::string& id, const std::string& name,
                               engine::TriMesh base, store::SessionStore& store, ThreadPool& pool,
                               const SessionOptions& options, SessionMetrics* metrics,
                               std::shared_ptr<Session>* out) {
  const std::string bytes = engine::encode_mesh_snapshot(base);
  if (store::Status s = store.create_session(id, name, kBaseKind, bytes); !s) return from_store(s);
  std::shared_ptr<Session> session(
      new Session(id, name, now_ms(), store, pool, options, metrics));
  if (engine::Status s = session->load_from_store(); !s) {
    store.delete_session(id);
    return s;
  }
  *out = std::move(session);
  return engine::Status::ok();
}

engine::Status Session::restore(const std::string& id, store::SessionStore& store,
                                ThreadPool& pool, const SessionOptions& options,
                                SessionMetrics* metrics, std::shared_ptr<Session>* out) {
  store::StoredSession stored;
  if (store::Status s = store.load_session(id, &stored); !s) return from_store(s);
  std::shared_ptr<Session> session(new Session(id, stored.info.name, stored.info.created_at_ms,
                                               store, pool, options, metrics));
  if (engine::Status s = session->load_from_store(); !s) return s;
  *out = std::move(session);
  return engine::Status::ok();
}

// Newest loadable checkpoint (else the base), then the log after it, then the ends of the
// strokes the log leaves open. Runs before the session is shared, or on its strand.
engine::Status Session::load_from_store() {
  const auto started = Clock::now();
  store::StoredSession stored;
  if (store::Status s = store_.load_session(id_, &stored); !s) return from_store(s);
  if (stored.base_kind != kBaseKind)
    return engine::internal_error("session " + id_ + " has an unknown base kind '" +
                                  stored.base_kind + "'");
  std::uint64_t from_seq = 0;
  std::optional<engine::Sculptor> sculptor;
  std::int64_t max_seq = INT64_MAX;
  for (int attempt = 0; attempt < store::kSnapshotsKept && !sculptor; ++attempt) {
    std::optional<store::Snapshot> snap;
    if (store::Status s = store_.latest_snapshot(id_, &snap, max_seq); !s) return from_store(s);
    if (!snap) break;
    if (engine::Status s = mesh_from_bytes(snap->payload, SIZE_MAX, sculptor, options_); !s) {
      log(Level::kWarn, "checkpoint unreadable, trying an older one",
          {{"session", id_}, {"seq", snap->seq}, {"error", s.message()}});
      max_seq = snap->seq - 1;
      continue;
    }
    from_seq = static_cast<std::uint64_t>(snap->seq);
  }
  if (!sculptor) {
    if (engine::Status s = mesh_from_bytes(stored.base, SIZE_MAX, sculptor, options_); !s)
      return engine::internal_error("session " + id_ + ": base unreadable: " + s.message());
  }
  sculptor_ = std::move(sculptor);
  checkpoint_seq_ = from_seq;
  seq_ = from_seq;

  std::uint32_t max_key = 0;
  std::size_t replayed = 0;
  engine::Status failed;
  const store::Status read = store_.read_events(
      id_, static_cast<std::int64_t>(from_seq), [&](std::int64_t seq, std::string_view payload) {
        v1::LoggedEvent logged;
        if (!logged.ParseFromArray(payload.data(), static_cast<int>(payload.size()))) {
          failed = engine::internal_error("event " + std::to_string(seq) + " is unreadable");
          return false;
        }
        // note: every logged event was applied once; it applies again the same way
        if (engine::Status s = apply_event(logged.participant_id(), logged.event()); !s)
          log(Level::kWarn, "logged event no longer applies",
              {{"session", id_}, {"seq", seq}, {"error", s.message()}});
        max_key = std::max(max_key, logged.participant_id());
        seq_ = static_cast<std::uint64_t>(seq);
        ++replayed;
        // the live session checkpointed here; the crash came before its checkpoint was stored
        if (checkpoint_due()) rebase();
        return true;
      });
  if (!read) return from_store(read);
  if (!failed) return failed;
  // note: never below an id already handed out (a reload after a store failure keeps the
  // connected participants, who may not have logged anything yet)
  next_participant_id_ = std::max(next_participant_id_.load(), max_key + 1);

  // strokes whose participants are gone: end them, as leave() would have
  for (engine::StrokeKey key : sculptor_->open_strokes()) {
    end_stroke_of(static_cast<std::uint32_t>(key));
  }
  if (!pending_log_.empty()) {
    if (store::Status s = store_.append_events(id_, static_cast<std::int64_t>(seq_ - pending_log_.size() + 1), pending_log_); !s)
      return from_store(s);
    pending_log_.clear();
  }
  if (checkpoint_due()) rebase();
  // the newest rebuild's bytes are the checkpoint a further restart starts from
  if (checkpoint_seq_ > from_seq) {
    if (store::Status s = store_.put_snapshot(id_, static_cast<std::int64_t>(checkpoint_seq_),
                                              checkpoint_bytes_);
        !s)
      log(Level::kWarn, "checkpoint not stored", {{"session", id_}, {"error", s.message()}});
  }
  checkpoint_bytes_.clear();
  pending_acks_.clear();
  pending_dab_arrivals_.clear();
  published_seq_ = seq_;
  sculptor_->mesh().drain_dirty();
  grid_ = grid_for(sculptor_->mesh(), options_);
  reencode_all();
  update_summary();
  if (replayed > 0 || from_seq > 0)
    log(Level::kInfo, "session restored",
        {{"session", id_}, {"checkpoint_seq", from_seq}, {"replayed", replayed},
         {"seq", seq_}, {"faces", sculptor_->mesh().n_live_faces()},
         {"ms", seconds_since(started) * 1e3}});
  return engine::Status::ok();
}

// --- public API ---------------------------------------------------------------------------

v1::SessionInfo to_session_info(const SessionSummary& summary) {
  v1::SessionInfo info;
  info.set_session_id(summary.id);
  info.set_name(summary.name);
  info.set_created_at_ms(summary.created_at_ms);
  info.set_seq(summary.seq);
  info.set_faces(summary.faces);
  info.set_participants(summary.participants);
  return info;
}

SessionSummary Session::summary() const {
  std::lock_guard lock(summary_mutex_);
  return summary_;
}

std::shared_ptr<Participant> Session::join(const std::string& display_name,
                                           std::uint64_t resume_after_seq, bool viewer) {
  if (closing_) return nullptr;
  const std::uint32_t id = viewer ? 0 : next_participant_id_++;
  auto p = std::make_shared<Participant>(id, display_name, viewer, options_.max_events_per_second,
                                         metrics_ ? &metrics_->outbox_pending_bytes : nullptr);
  if (metrics_) metrics_->participants.inc();
  strand_->post([self = shared_from_this(), p, resume_after_seq] {
    self->welcome(p, resume_after_seq);
  });
  return p;
}

void Session::leave(const std::shared_ptr<Participant>& participant) {
  if (metrics_) metrics_->participants.dec();
  strand_->post([self = shared_from_this(), participant] {
    if (participant->viewer()) {
      std::erase(self->viewers_, participant);
    } else {
      if (self->sculptor_->in_stroke(participant->id())) self->end_stroke_of(participant->id());
      self->participants_.erase(participant->id());
      self->presence_dirty_ = true;
      self->flush();  // the end is logged (and a due checkpoint taken) before anything else
    }
    participant->outbox().close(0, "left");
    self->update_summary();
  });
}

void Session::submit(const std::shared_ptr<Participant>& participant,
                     const v1::ClientMessage& message) {
  const Clock::time_point arrival = Clock::now();
  if (!participant->take_token(arrival)) {
    if (metrics_) metrics_->events_refused.inc();
    participant->outbox().push_error(
        grpc_code(engine::ErrorCode::kResourceExhausted),
        "more than " + std::to_string(static_cast<long long>(options_.max_events_per_second)) +
            " messages per second; this one was dropped",
        message.client_seq());
    return;
  }
  strand_->post([self = shared_from_this(), participant, message, arrival] {
    self->handle(participant, message, arrival);
  });
}

void Session::tick() {
  if (!work_pending_ || tick_posted_.exchange(true)) return;
  strand_->post([self = shared_from_this()] {
    self->tick_posted_ = false;
    self->flush_async();
  });
}

void Session::describe(std::function<void(v1::SessionInfo)> done) {
  strand_->post([self = shared_from_this(), done = std::move(done)] {
    self->flush();
    v1::SessionInfo info = to_session_info(self->summary());
    info.set_seq(self->published_seq_);
    info.set_faces(static_cast<std::uint32_t>(self->sculptor_->mesh().n_live_faces()));
    info.set_participants(static_cast<std::uint32_t>(self->participants_.size()));
    info.set_mesh_fingerprint(self->sculptor_->mesh().fingerprint());
    info.set_mirror_checksum(self->mirror_checksum());
    done(std::move(info));
  });
}

void Session::export_mesh(v1::UploadedMesh::Format format,
                          std::function<void(engine::Status, v1::ExportResponse)> done) {
  strand_->post([self = shared_from_this(), format, done = std::move(done)] {
    self->flush();
    v1::ExportResponse response;
    response.set_seq(self->published_seq_);
    const engine::TriMesh mesh = self->sculptor_->mesh().export_mesh();
    std::string bytes;
    engine::Status status;
    switch (format) {
      case v1::UploadedMesh::FORMAT_OBJ:
        status = engine::write_mesh_data(mesh, engine::MeshFormat::kObj, bytes);
        break;
      case v1::UploadedMesh::FORMAT_PLY:
        status = engine::write_mesh_data(mesh, engine::MeshFormat::kPly, bytes);
        break;
      case v1::UploadedMesh::FORMAT_DRACO: {
        std::vector<float> positions;
        std::vector<std::uint32_t> indices;
        positions.reserve(mesh.n_vertices() * 3);
        for (auto v : mesh.vertices())
          for (int k = 0; k < 3; ++k) positions.push_back(mesh.point(v)[k]);
        indices.reserve(mesh.n_faces() * 3);
        for (auto f : mesh.faces())
          for (auto v : engine::face_vertices(mesh, f))
            indices.push_back(static_cast<std::uint32_t>(v.idx()));
        std::string error;
        if (!codec::encode_mesh(positions, indices, self->options_.position_bits, bytes, &error))
          status = engine::internal_error("draco export failed: " + error);
        break;
      }
      default:
        status = engine::invalid_argument("unknown export format " + std::to_string(format));
    }
    if (status) response.set_data(std::move(bytes));
    done(std::move(status), std::move(response));
  });
}

void Session::shutdown(std::function<void()> done) {
  closing_ = true;
  strand_->post([self = shared_from_this(), done = std::move(done)] {
    self->flush();
    self->shut_down_ = true;
    for (const auto& p : self->recipients())
      p->outbox().close(grpc_code(engine::ErrorCode::kUnavailable), "server shutting down");
    done();
  });
}

// --- the strand ---------------------------------------------------------------------------

std::vector<std::shared_ptr<Participant>> Session::recipients() const {
  std::vector<std::shared_ptr<Participant>> all;
  all.reserve(participants_.size() + viewers_.size());
  for (const auto& [id, p] : participants_) all.push_back(p);
  all.insert(all.end(), viewers_.begin(), viewers_.end());
  return all;
}

void Session::welcome(const std::shared_ptr<Participant>& p, std::uint64_t resume_after_seq) {
  if (shut_down_) {
    p->outbox().close(grpc_code(engine::ErrorCode::kUnavailable), "server shutting down");
    return;
  }
  flush();  // the newcomer starts from the published state, with nothing in flight
  if (p->viewer()) {
    viewers_.push_back(p);
  } else {
    participants_[p->id()] = p;
    presence_dirty_ = true;
  }
  update_summary();
  v1::Joined joined;
  joined.set_participant_id(p->id());
  v1::SessionInfo* info = joined.mutable_session();
  *info = to_session_info(summary());
  info->set_seq(published_seq_);
  p->outbox().push_joined(joined);

  // note: strictly after the floor: a mirror at the floor's very seq may hold the chunks
  // from before the re-grid, checkpoint or restart that renumbered them
  if (resume_after_seq > resume_floor_ && resume_after_seq <= published_seq_) {
    std::vector<EncodedChunk> updates;
    for (const auto& [id, c] : chunks_)
      if (c.changed_seq > resume_after_seq)
        updates.push_back({static_cast<std::uint32_t>(id), c.version, c.draco});
    std::vector<std::uint32_t> removed;
    for (const auto& [seq, id] : removals_)
      if (seq > resume_after_seq && !chunks_.count(id)) removed.push_back(static_cast<std::uint32_t>(id));
    p->outbox().push_changes(published_seq_, updates, removed, {});
  } else {
    p->outbox().push_snapshot(make_snapshot());
    if (metrics_) metrics_->snapshots_sent.inc();
  }
  send_presence();
}

void Session::handle(const std::shared_ptr<Participant>& p, const v1::ClientMessage& message,
                     Clock::time_point arrival) {
  if (shut_down_) {
    p->outbox().push_error(grpc_code(engine::ErrorCode::kUnavailable), "server shutting down",
                           message.client_seq());
    return;
  }
  const auto refuse = [&](const engine::Status& s) {
    if (metrics_) metrics_->events_refused.inc();
    p->outbox().push_error(grpc_code(s.code()), s.message(), message.client_seq());
  };
  switch (message.message_case()) {
    case v1::ClientMessage::kCursor: {
      const v1::Cursor& c = message.cursor();
      if (c.has_position() && !finite(c.position()))
        return refuse(engine::invalid_argument("cursor position must be finite"));
      if (c.has_position())
        p->cursor_ = c.position();
      else
        p->cursor_.reset();
      presence_dirty_ = true;
      work_pending_ = true;
      // note: events applied while a flush was in flight must not wait for the tick
      if (!pending_log_.empty() && strand_->queued() == 0) flush_async();
      return;
    }
    case v1::ClientMessage::kEvent:
      break;
    case v1::ClientMessage::kHello:
      return refuse(engine::invalid_argument("hello may only be the first message"));
    default:
      return refuse(engine::invalid_argument("empty client message"));
  }
  const v1::StrokeEvent& event = message.event();
  const auto t0 = Clock::now();
  if (engine::Status s = apply_event(p->id(), event); !s) return refuse(s);
  if (event.has_dab()) {
    if (metrics_) {
      metrics_->dab_apply_seconds.observe(seconds_since(t0));
      metrics_->dabs_applied.inc();
    }
    p->tick_dabs_.push_back(event.dab().client_seq());
    pending_dab_arrivals_.push_back(arrival);
  }
  record(p->id(), event);
  pending_acks_.push_back({p, seq_, message.client_seq()});
  // note: checkpoint points depend on the event sequence only (never on tick timing), so a
  // replay of the same events checkpoints at the same seqs: `sculpt-server replay
  // --checkpoint-every N` reproduces this session bit for bit
  if (checkpoint_due()) return flush();
  // Flush when nothing waits behind this event: alone, a dab is published at once; under
  // load, the events queued behind it are applied first and share one flush (one fsync,
  // one encode per chunk), so batches grow with the load instead of latency. The tick
  // period bounds how long a busy strand may go without publishing.
  if (strand_->queued() == 0 || Clock::now() - last_flush_ >= options_.tick_period)
    flush_async();
}

engine::Status Session::apply_event(std::uint32_t key, const v1::StrokeEvent& event) {
  engine::Sculptor& s = *sculptor_;
  switch (event.event_case()) {
    case v1::StrokeEvent::kBegin: {
      engine::BrushSettings brush;
      if (engine::Status st = adapter::to_engine(event.begin(), brush); !st) return st;
      return s.begin_stroke(brush, key);
    }
    case v1::StrokeEvent::kDab: {
      engine::Dab dab;
      if (engine::Status st = adapter::to_engine(event.dab(), dab); !st) return st;
      return s.dab(dab, nullptr, key);
    }
    case v1::StrokeEvent::kEnd:
      return s.end_stroke(key);
    case v1::StrokeEvent::kUndo:
      return s.undo();
    case v1::StrokeEvent::kRedo:
      return s.redo();
    case v1::StrokeEvent::EVENT_NOT_SET:
      break;
  }
  return adapter::check_event(event);  // the adapter's one message for an empty event
}

void Session::record(std::uint32_t key, const v1::StrokeEvent& event) {
  v1::LoggedEvent logged;
  logged.set_participant_id(key);
  *logged.mutable_event() = event;
  pending_log_.push_back(logged.SerializeAsString());
  ++seq_;
  work_pending_ = true;
  if (metrics_) metrics_->events_applied.inc();
}

void Session::end_stroke_of(std::uint32_t key) {
  v1::StrokeEvent end;
  end.mutable_end();
  if (apply_event(key, end)) record(key, end);
}

void Session::flush() {
  settle();
  start_flush(/*wait=*/true);
}

void Session::flush_async() {
  if (in_flight_ && !land_if_done()) {
    work_pending_ = true;  // on_done() starts the next one
    return;
  }
  start_flush(/*wait=*/false);
}

// note: on_done() is queued behind whatever the strand has to do; a strand with a
// backlog of events lands the flush here instead (once its append and encode are done), so
// its acks do not wait for the backlog
bool Session::land_if_done() {
  {
    std::lock_guard lock(in_flight_->mutex);
    if (!in_flight_->done) return false;
  }
  const std::shared_ptr<Publication> pub = std::move(in_flight_);
  in_flight_.reset();
  land(*pub);
  return true;
}

void Session::start_flush(bool wait) {
  work_pending_ = false;
  last_flush_ = Clock::now();
  if (shut_down_) return;
  auto pub = std::make_shared<Publication>();
  pub->seq = seq_;
  pub->acks = std::move(pending_acks_);
  pending_acks_.clear();
  pub->dab_arrivals = std::move(pending_dab_arrivals_);
  pending_dab_arrivals_.clear();
  pub->has_changes = seq_ != published_seq_ || sculptor_->mesh().has_dirty();
  if (pub->has_changes) {
    for (const auto& p : recipients()) {
      pub->recipients.emplace_back(p, std::move(p->tick_dabs_));
      p->tick_dabs_.clear();
    }
    prepare_changes(*pub);
  }
  // note: a re-grid publishes a snapshot of the mesh as it is, so it waits here
  const bool in_background = !wait && !pub->regrid && !pending_log_.empty();
  if (!in_background) encode_jobs(pub->jobs);
  if (pending_log_.empty()) return land(*pub);
  const auto first_seq = static_cast<std::int64_t>(seq_ - pending_log_.size() + 1);
  std::vector<std::string> log_batch = std::move(pending_log_);
  pending_log_.clear();
  pub->handed_off = Clock::now();
  if (!in_background) {
    pub->status = store_.append_events(id_, first_seq, log_batch);
    pub->durable_at = Clock::now();
    return land(*pub);
  }
  in_flight_ = pub;
  pub->parts_pending = pub->jobs.empty() ? 1 : 2;
  if (pub->jobs.empty()) {
    pub->encode_claimed = true;  // nothing to encode
  } else {
    // note: the Draco work leaves the strand, which applies the next events meanwhile
    pool_.post_urgent([self = shared_from_this(), pub] {
      if (pub->encode_claimed.exchange(true)) return;  // settle() did it
      self->encode_jobs(pub->jobs);
      finish_part(self, pub);
    });
  }
  store_.append_events_async(id_, first_seq, std::move(log_batch),
                             [weak = weak_from_this(), pub](store::Status status) {
                               {
                                 std::lock_guard lock(pub->mutex);
                                 pub->status = std::move(status);
                                 pub->durable_at = Clock::now();
                               }
                               finish_part(weak, pub);
                             });
}

void Session::finish_part(const std::weak_ptr<Session>& weak,
                          const std::shared_ptr<Publication>& pub) {
  {
    std::lock_guard lock(pub->mutex);
    if (--pub->parts_pending > 0) return;
  }
  // note: posted before `done` is set, so a settle() that returns has seen the post happen
  // while the pool still runs
  if (auto self = weak.lock()) self->strand_->post_urgent([self, pub] { self->on_done(pub); });
  {
    std::lock_guard lock(pub->mutex);
    pub->done = true;
  }
  pub->finished.notify_all();
}

void Session::settle() {
  if (!in_flight_) return;
  const std::shared_ptr<Publication> pub = std::move(in_flight_);
  in_flight_.reset();
  // note: never wait on a pool task that has not started (every pool thread could be
  // waiting like this one): an encode nobody claimed yet runs here
  if (!pub->encode_claimed.exchange(true)) {
    encode_jobs(pub->jobs);
    finish_part(weak_from_this(), pub);
  }
  {
    std::unique_lock lock(pub->mutex);
    pub->finished.wait(lock, [&] { return pub->done; });
  }
  land(*pub);
}

void Session::on_done(const std::shared_ptr<Publication>& pub) {
  if (in_flight_ != pub) return;  // settle() landed it already
  in_flight_.reset();
  // note: the writer set the status before posting this, so the strand's queue orders it
  land(*pub);
  // what was applied while the append ran goes now, unless more events wait on the strand
  // (the last of them flushes)
  if (work_pending_ && strand_->queued() == 0) flush_async();
}

void Session::land(Publication& pub) {
  if (metrics_ && pub.handed_off != Clock::time_point{})
    metrics_->store_append_seconds.observe(
        std::chrono::duration<double>(pub.durable_at - pub.handed_off).count());
  if (!pub.status) {
    // the flush's events and everything applied after them are refused
    pending_acks_.insert(pending_acks_.begin(), std::make_move_iterator(pub.acks.begin()),
                         std::make_move_iterator(pub.acks.end()));
    return reload_after_store_failure(from_store(pub.status));
  }
  for (const PendingAck& a : pub.acks) a.participant->outbox().push_ack(a.seq, a.client_seq);
  if (pub.regrid) {
    regrid_and_publish(pub);
  } else if (pub.has_changes) {
    publish(pub);
  }
  if (metrics_)
    for (const Clock::time_point t : pub.dab_arrivals)
      metrics_->dab_to_publish_seconds.observe(seconds_since(t));
  if (presence_dirty_) send_presence();
  update_summary();
  maybe_checkpoint();  // nothing is in flight here: every caller took it out first
}

bool Session::extract(engine::ChunkId id, EncodeJob& job, bool* outside_grid) {
  engine::ChunkGeometry g;
  sculptor_->mesh().chunk_geometry(id, g);
  if (g.indices.empty()) return false;
  for (std::size_t i = 0; i < g.positions.size(); i += 3) {
    if (!codec::contains(grid_, g.positions[i], g.positions[i + 1], g.positions[i + 2])) {
      *outside_grid = true;
      return false;
    }
  }
  job.id = id;
  job.data.chunk_id = static_cast<std::uint32_t>(id);
  job.data.positions = std::move(g.positions);
  job.data.normals = std::move(g.normals);
  job.data.indices = std::move(g.indices);
  return true;
}

void Session::encode_range(EncodeJob* begin, EncodeJob* end, codec::ChunkEncoder& encoder) const {
  for (EncodeJob* job = begin; job != end; ++job) {
    auto bytes = std::make_shared<std::string>();
    std::string error;
    const auto t0 = Clock::now();
    job->ok = encoder.encode(job->data, *bytes, &error);
    if (!job->ok) {
      log(Level::kError, "chunk encode failed",
          {{"session", id_}, {"chunk", job->id}, {"error", error}});
      continue;
    }
    if (metrics_) {
      metrics_->chunk_encode_seconds.observe(seconds_since(t0));
      metrics_->chunks_encoded.inc();
      metrics_->chunk_bytes_encoded.add(static_cast<std::uint64_t>(bytes->size()));
    }
    job->bytes = std::move(bytes);
  }
}

// Encodes the flush's chunks in two halves: one here, one on another pool thread, so one
// flush's encoding is not bound to one core. Never waits on a thread that is not
// running the work: if no pool thread has picked the first half up by the time this one is
// done, this thread does it too (so strands waiting on each other cannot deadlock the pool).
// When no thread is idle the other cores are busy with other sessions: the split would
// only add a hand-off, so it all runs here.
void Session::encode_jobs(std::vector<EncodeJob>& jobs) {
  const std::size_t n = jobs.size();
  if (n < 2 || !pool_.has_idle_thread()) {
    encode_range(jobs.data(), jobs.data() + n, *encoder_);
    return;
  }
  struct Handoff {
    std::atomic<bool> claimed{false};
    std::promise<void> done;
  };
  auto handoff = std::make_shared<Handoff>();
  std::future<void> done = handoff->done.get_future();
  EncodeJob* const begin = jobs.data();
  EncodeJob* const mid = jobs.data() + n / 2;
  const auto first_half = [this, begin, mid] {
    codec::ChunkEncoder encoder(grid_, codec::EncodeOptions{options_.encode_speed});
    encode_range(begin, mid, encoder);
  };
  pool_.post_urgent([handoff, first_half] {
    if (handoff->claimed.exchange(true)) return;  // the strand's thread took it
    first_half();
    handoff->done.set_value();
  });
  encode_range(mid, jobs.data() + n, *encoder_);
  if (!handoff->claimed.exchange(true)) {
    first_half();
  } else {
    done.wait();
  }
}

void Session::commit(const EncodeJob& job, std::uint64_t seq, ChunkState& state) {
  state.version = ++version_counter_;
  state.draco = job.bytes;
  state.changed_seq = seq;
  state.checksum.reset();
}

void Session::prepare_changes(Publication& pub) {
  const engine::ChunkChanges changes = sculptor_->mesh().drain_dirty();
  pub.jobs.reserve(changes.updated.size());
  for (const engine::ChunkId id : changes.updated) {
    bool outside = false;
    if (extract(id, pub.jobs.emplace_back(), &outside)) continue;
    pub.jobs.pop_back();
    if (outside) {  // every chunk again, on a new grid, when the flush lands
      pub.regrid = true;
      pub.jobs.clear();
      pub.removed.clear();
      return;
    }
    // an alive chunk without faces is not a mesh: for a mirror it is gone
    pub.removed.push_back(id);
  }
  pub.removed.insert(pub.removed.end(), changes.removed.begin(), changes.removed.end());
}

void Session::publish(Publication& pub) {
  std::vector<EncodedChunk> updates;
  std::vector<std::uint32_t> removed;
  for (const EncodeJob& job : pub.jobs) {
    if (!job.ok) continue;
    ChunkState& state = chunks_[job.id];
    commit(job, pub.seq, state);
    updates.push_back({static_cast<std::uint32_t>(job.id), state.version, state.draco});
  }
  for (const engine::ChunkId id : pub.removed) {
    if (chunks_.erase(id)) {
      removed.push_back(static_cast<std::uint32_t>(id));
      removals_.emplace_back(pub.seq, id);
    }
  }
  while (removals_.size() > kMaxRemovalsKept) {
    resume_floor_ = std::max(resume_floor_, removals_.front().first);
    removals_.pop_front();
  }
  for (const auto& [p, dabs] : pub.recipients)
    p->outbox().push_changes(pub.seq, updates, removed, dabs);
  published_seq_ = pub.seq;
}

void Session::regrid_and_publish(Publication& pub) {
  grid_ = grid_for(sculptor_->mesh(), options_);
  published_seq_ = seq_;  // the snapshot below is of the mesh at seq_ (nothing in flight)
  if (metrics_) metrics_->regrids.inc();
  log(Level::kInfo, "session re-gridded",
      {{"session", id_}, {"seq", seq_}, {"range", static_cast<double>(grid_.range)}});
  reencode_all();
  for (const auto& [p, dabs] : pub.recipients) p->outbox().push_changes(seq_, {}, {}, dabs);
}

void Session::reencode_all() {
  encoder_.emplace(grid_, codec::EncodeOptions{options_.encode_speed});
  chunks_.clear();
  removals_.clear();
  const engine::ChunkIndex& index = sculptor_->mesh().chunks();
  std::vector<EncodeJob> jobs;
  for (std::size_t i = 0; i < index.id_count(); ++i) {
    const auto id = static_cast<engine::ChunkId>(i);
    if (!index.is_alive(id)) continue;
    bool outside = false;
    if (extract(id, jobs.emplace_back(), &outside)) continue;
    jobs.pop_back();
    // note: cannot happen with a grid made for these bounds
    if (outside) log(Level::kError, "chunk outside a fresh grid", {{"session", id_}, {"chunk", id}});
  }
  encode_jobs(jobs);
  for (const EncodeJob& job : jobs)
    if (job.ok) commit(job, seq_, chunks_[job.id]);
  sculptor_->mesh().drain_dirty();
  resume_floor_ = seq_;
  const auto all = recipients();
  if (!all.empty()) {
    const auto snapshot = make_snapshot();
    for (const auto& p : all) p->outbox().push_snapshot(snapshot);
    if (metrics_) metrics_->snapshots_sent.add(static_cast<std::uint64_t>(all.size()));
  }
}

std::uint64_t Session::mirror_checksum() {
  std::map<std::uint32_t, std::uint64_t> sums;
  for (auto& [id, c] : chunks_) {
    if (!c.checksum) {
      codec::DecodedChunk decoded;
      std::string error;
      if (!codec::decode_chunk(*c.draco, decoded, &error)) {
        log(Level::kError, "own chunk does not decode", {{"session", id_}, {"error", error}});
        c.checksum = 0;
      } else {
        c.checksum = codec::geometry_checksum(decoded);
      }
    }
    sums[static_cast<std::uint32_t>(id)] = *c.checksum;
  }
  return codec::mirror_checksum(sums);
}

std::shared_ptr<const v1::Snapshot> Session::make_snapshot() {
  auto snapshot = std::make_shared<v1::Snapshot>();
  snapshot->set_seq(published_seq_);
  v1::QuantizationGrid* g = snapshot->mutable_grid();
  g->mutable_origin()->set_x(grid_.origin[0]);
  g->mutable_origin()->set_y(grid_.origin[1]);
  g->mutable_origin()->set_z(grid_.origin[2]);
  g->set_range(grid_.range);
  g->set_position_bits(static_cast<std::uint32_t>(grid_.position_bits));
  g->set_normal_bits(static_cast<std::uint32_t>(grid_.normal_bits));
  for (const auto& [id, c] : chunks_) {
    v1::ChunkUpdate* u = snapshot->add_chunks();
    u->set_chunk_id(static_cast<std::uint32_t>(id));
    u->set_version(c.version);
    u->set_draco(*c.draco);
  }
  snapshot->set_mirror_checksum(mirror_checksum());
  return snapshot;
}

bool Session::checkpoint_due() const {
  return !sculptor_->in_stroke() && seq_ - checkpoint_seq_ >= options_.snapshot_every;
}

void Session::rebase() {
  if (engine::Status s = sculptor_->rebase(&checkpoint_bytes_); !s) {
    log(Level::kError, "rebase failed", {{"session", id_}, {"error", s.message()}});
    return;
  }
  checkpoint_seq_ = seq_;
}

void Session::maybe_checkpoint() {
  if (!checkpoint_due() || !pending_log_.empty()) return;  // only what is durable
  const auto t0 = Clock::now();
  rebase();
  if (checkpoint_seq_ != seq_) return;
  if (store::Status s = store_.put_snapshot(id_, static_cast<std::int64_t>(seq_), checkpoint_bytes_);
      !s) {
    // the session goes on from the rebuilt mesh anyway; a restart replays the log instead
    log(Level::kWarn, "checkpoint not stored", {{"session", id_}, {"error", s.message()}});
  } else if (metrics_) {
    metrics_->checkpoints.inc();
  }
  log(Level::kInfo, "checkpoint",
      {{"session", id_}, {"seq", seq_}, {"bytes", checkpoint_bytes_.size()},
       {"ms", seconds_since(t0) * 1e3}});
  checkpoint_bytes_.clear();
  reencode_all();  // chunk ids were renumbered: everyone gets a snapshot
}

void Session::reload_after_store_failure(const engine::Status& why) {
  log(Level::kError, "stroke log append failed; reloading the session from the store",
      {{"session", id_}, {"error", why.message()}});
  for (const PendingAck& a : pending_acks_)
    a.participant->outbox().push_error(grpc_code(engine::ErrorCode::kUnavailable),
                                       "not persisted: " + why.message(), a.client_seq);
  pending_acks_.clear();
  pending_log_.clear();
  pending_dab_arrivals_.clear();
  for (const auto& p : recipients()) p->tick_dabs_.clear();
  if (engine::Status s = load_from_store(); !s) {
    log(Level::kError, "session reload failed; closing it", {{"session", id_}, {"error", s.message()}});
    shut_down_ = true;
    for (const auto& p : recipients())
      p->outbox().close(grpc_code(engine::ErrorCode::kInternal), "session storage failed");
  }
}

void Session::send_presence() {
  presence_dirty_ = false;
  auto presence = std::make_shared<v1::Presence>();
  for (const auto& [id, p] : participants_) {
    v1::Participant* out = presence->add_participants();
    out->set_participant_id(id);
    out->set_display_name(p->display_name());
    if (p->cursor_) *out->mutable_cursor() = *p->cursor_;
  }
  for (const auto& p : recipients()) p->outbox().push_presence(presence);
}

void Session::update_summary() {
  std::lock_guard lock(summary_mutex_);
  summary_.seq = published_seq_;
  summary_.faces = static_cast<std::uint32_t>(sculptor_->mesh().n_live_faces());
  summary_.participants = static_cast<std::uint32_t>(participants_.size());
}

}  // namespace sculpt::session
