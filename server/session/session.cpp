#include "session/session.h"

#include <utility>

#include "codec/glb.h"
#include "codec/mesh_codec.h"
#include "engine/mesh/mesh_io.h"

namespace sculpt::session {

Session::Session(std::string id, std::string name, std::int64_t created_at_ms,
                 store::KeyHashes keys, store::SessionStore& store, ThreadPool& pool,
                 const SessionOptions& options, SessionMetrics* metrics, std::int64_t lease_epoch)
    : id_(std::move(id)),
      name_(std::move(name)),
      created_at_ms_(created_at_ms),
      keys_(std::move(keys)),
      lease_epoch_(lease_epoch),
      store_(store),
      options_(options),
      metrics_(metrics),
      pool_(pool),
      strand_(Strand::create(pool)),
      history_(engine::SculptorOptions{}.history_budget_bytes,
               [this](const std::string& author) { return author_name(author); }),
      chunks_(id_, pool, options.position_bits, options.normal_bits, options.encode_speed,
              metrics) {
  summary_.id = id_;
  summary_.name = name_;
  summary_.created_at_ms = created_at_ms_;
}

Session::~Session() {
  if (options_.memory) options_.memory->update(memory_bytes_, 0);
}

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

void Session::tick() {
  if (store_failing_ && !retry_posted_.exchange(true)) {
    strand_->post([self = shared_from_this()] {
      self->retry_posted_ = false;
      self->retry_store();
    });
  }
  if (!work_pending_ || tick_posted_.exchange(true)) return;
  strand_->post([self = shared_from_this()] {
    self->tick_posted_ = false;
    // note: a coalescing session waits for its effective tick; work_pending_ stays set, so
    // a later tick comes back for it
    if (!self->coalescing() || self->flush_due()) self->flush_async();
  });
}

bool Session::begin_unload(Clock::duration idle) {
  std::lock_guard lock(attach_mutex_);
  if (closing_ || attached_ > 0 ||
      Clock::now() - Clock::time_point(Clock::duration(last_active_.load())) < idle)
    return false;
  closing_ = true;
  return true;
}

void Session::describe(std::function<void(v1::SessionInfo)> done) {
  touch();
  strand_->post([self = shared_from_this(), done = std::move(done)] {
    self->flush();
    v1::SessionInfo info = to_session_info(self->summary());
    info.set_seq(self->published_seq_);
    info.set_faces(static_cast<std::uint32_t>(self->sculptor_->mesh().n_live_faces()));
    info.set_participants(static_cast<std::uint32_t>(self->participants_.size()));
    info.set_mesh_fingerprint(self->sculptor_->mesh().fingerprint());
    info.set_mirror_checksum(self->chunks_.replica_checksum());
    done(std::move(info));
  });
}

void Session::export_mesh(v1::UploadedMesh::Format format,
                          std::function<void(engine::Status, v1::ExportResponse)> done) {
  touch();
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
      case v1::UploadedMesh::FORMAT_DRACO:
      case v1::UploadedMesh::FORMAT_GLB: {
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
        if (format == v1::UploadedMesh::FORMAT_GLB) {
          if (!codec::encode_glb(positions, indices, self->name_, bytes, &error))
            status = engine::internal_error(error);
        } else if (!codec::encode_mesh(positions, indices, self->options_.position_bits, bytes,
                                       &error)) {
          status = engine::internal_error("draco export failed: " + error);
        }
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
  close(engine::unavailable("server shutting down"), std::move(done));
}

void Session::end_deleted(std::function<void()> done) {
  close(engine::not_found("session " + id_ + " was deleted"), std::move(done));
}

void Session::end_serving(engine::Status reason, std::function<void()> done) {
  close(std::move(reason), std::move(done));
}

void Session::close(engine::Status reason, std::function<void()> done) {
  closing_ = true;  // the events still queued are dropped unapplied
  // note: urgent, so it runs after the task in progress rather than behind the backlog
  strand_->post_urgent(
      [self = shared_from_this(), reason = std::move(reason), done = std::move(done)] {
        if (!self->shut_down_) self->flush();
        // note: start_flush() does nothing from now on: no event, stroke end or checkpoint of
        // this session reaches the store again
        self->shut_down_ = true;
        self->shut_down_reason_ = reason;
        for (const auto& p : self->recipients()) p->outbox().close(reason);
        done();
      });
}

}  // namespace sculpt::session
