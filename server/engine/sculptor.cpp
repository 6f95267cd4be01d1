#include "engine/sculptor.h"

#include <cmath>
#include <sstream>

#include "engine/history.h"
#include "engine/mesh/mesh_io.h"

namespace sculpt::engine {
namespace {

std::string str(float x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

// A radius above this many times the mesh's bounding diagonal is a mistake, not a brush.
constexpr float kMaxRadiusPerDiagonal = 4.0f;
// The detail size may not be finer than this fraction of the radius: one dab would have to
// create millions of faces.
constexpr float kMinDetailPerRadius = 1.0f / 500.0f;

}  // namespace

Sculptor::Sculptor(AdaptiveMesh mesh, SculptorOptions options)
    : mesh_(std::move(mesh)),
      options_(std::move(options)),
      pipeline_(options_.pipeline),
      history_(std::make_unique<History>(options_.history_budget_bytes)) {}

Sculptor::~Sculptor() = default;
Sculptor::Sculptor(Sculptor&&) noexcept = default;
Sculptor& Sculptor::operator=(Sculptor&&) noexcept = default;

std::size_t Sculptor::undo_depth() const { return history_->undo_depth(); }
std::size_t Sculptor::redo_depth() const { return history_->redo_depth(); }
std::size_t Sculptor::history_bytes() const { return history_->bytes(); }

Status Sculptor::validate(const BrushSettings& b) const {
  if (Status s = check_brush(b); !s) return s;
  const float diagonal = mesh_.chunks().bounds().extent().norm();
  if (b.radius_world > kMaxRadiusPerDiagonal * std::max(diagonal, 1e-6f))
    return invalid_argument("brush radius " + str(b.radius_world) + " exceeds " +
                            str(kMaxRadiusPerDiagonal) + "x the mesh diagonal (" + str(diagonal) +
                            ")");
  if (b.detail_mode == DetailMode::kConstant &&
      b.detail_size < b.radius_world * kMinDetailPerRadius)
    return invalid_argument("detail size " + str(b.detail_size) + " is finer than radius/500");
  if (b.detail_mode == DetailMode::kBrushRelative && b.detail_size < kMinDetailPerRadius)
    return invalid_argument("brush-relative detail " + str(b.detail_size) + " is below 1/500");
  return Status::ok();
}

Status Sculptor::validate(const Dab& d, const BrushSettings& brush) const {
  if (Status s = check_dab(d); !s) return s;
  if (brush.detail_mode == DetailMode::kRelative) {
    if (d.pixel_size_world <= 0.0f)
      return invalid_argument("relative detail needs the dab's pixel size (> 0)");
    if (brush.detail_size * d.pixel_size_world < brush.radius_world * kMinDetailPerRadius)
      return invalid_argument("relative detail resolves finer than radius/500");
  }
  return Status::ok();
}

std::vector<StrokeKey> Sculptor::open_strokes() const {
  std::vector<StrokeKey> keys;
  for (const auto& [key, stroke] : open_) keys.push_back(key);
  return keys;
}

Status Sculptor::begin_stroke(const BrushSettings& brush, StrokeKey key) {
  if (open_.count(key)) return failed_precondition("a stroke is already open");
  if (Status s = validate(brush); !s) return s;
  if (open_.empty()) mesh_.begin_edit();
  open_.emplace(key, OpenStroke{brush, StrokeState{}});
  return Status::ok();
}

Status Sculptor::dab(const Dab& d, DabResult* result, StrokeKey key) {
  const auto it = open_.find(key);
  if (it == open_.end()) return failed_precondition("dab outside a stroke");
  OpenStroke& stroke = it->second;
  if (Status s = validate(d, stroke.brush); !s) return s;
  if (mesh_.n_live_faces() > options_.max_mesh_faces)
    return resource_exhausted("mesh has " + std::to_string(mesh_.n_live_faces()) +
                              " faces, above the limit of " +
                              std::to_string(options_.max_mesh_faces));
  DabResult local;
  pipeline_.apply(mesh_, stroke.brush, d, stroke.state, result ? *result : local);
  return Status::ok();
}

Status Sculptor::end_stroke(StrokeKey key) {
  const auto it = open_.find(key);
  if (it == open_.end()) return failed_precondition("no open stroke to end");
  open_.erase(it);
  if (!open_.empty()) return Status::ok();  // the shared undo step stays open
  auto record = mesh_.end_edit();
  if (!record->is_noop()) history_->push(std::move(record));
  // note: compaction renumbers handles, so it drops history; it runs only when deleted
  // elements outnumber live ones, with no stroke open, deterministically
  if (mesh_.n_deleted_faces() > std::max<std::size_t>(mesh_.n_live_faces(), 100000)) {
    history_->clear();
    mesh_.compact();
  }
  return Status::ok();
}

Status Sculptor::rebase(std::string* bytes) {
  if (in_stroke()) return failed_precondition("cannot rebase while a stroke is open");
  std::string image = encode_mesh_bytes(mesh_.export_mesh());
  TriMesh rebuilt;
  if (Status s = decode_mesh_bytes(image, rebuilt, MeshLimits{SIZE_MAX, SIZE_MAX, UINT64_MAX}); !s)
    return s;
  const ChunkOptions chunk_options = mesh_.chunk_options();
  *this = Sculptor(AdaptiveMesh(std::move(rebuilt), chunk_options), std::move(options_));
  if (bytes) *bytes = std::move(image);
  return Status::ok();
}

Status Sculptor::undo() {
  if (in_stroke()) return failed_precondition("cannot undo while a stroke is open");
  if (!history_->undo(mesh_)) return failed_precondition("nothing to undo");
  return Status::ok();
}

Status Sculptor::redo() {
  if (in_stroke()) return failed_precondition("cannot redo while a stroke is open");
  if (!history_->redo(mesh_)) return failed_precondition("nothing to redo");
  return Status::ok();
}

}  // namespace sculpt::engine
