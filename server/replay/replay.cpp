#include "replay/replay.h"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

#include "adapter/base_mesh.h"
#include "adapter/events.h"
#include "engine/mesh/adaptive_mesh.h"
#include "engine/mesh/geometry.h"
#include "engine/mesh/invariants.h"
#include "engine/mesh/mesh_io.h"
#include "engine/mesh/surface_quality.h"
#include "engine/ops/sculpt.h"
#include "engine/sculptor.h"
#include "replay/draw_profile.h"

namespace sculpt::replay {
namespace {

using Clock = std::chrono::steady_clock;

double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// A small streaming writer for the one report object: two-space indentation, keys in the
// order written, shortest round-trip numbers, non-finite numbers as null.
class JsonWriter {
 public:
  void begin_object(std::string_view key = {}) { open(key, '{'); }
  void end_object() { close('}'); }
  void begin_array(std::string_view key = {}) { open(key, '['); }
  void end_array() { close(']'); }

  void value(std::string_view key, std::string_view v) {
    prefix(key);
    string(v);
  }
  void value(std::string_view key, const char* v) { value(key, std::string_view(v)); }
  void value(std::string_view key, bool v) {
    prefix(key);
    s_ += v ? "true" : "false";
  }
  void value(std::string_view key, double v) {
    prefix(key);
    number(v);
  }
  void value(std::string_view key, std::uint64_t v) {
    prefix(key);
    s_ += std::to_string(v);
  }
  void value(std::string_view key, long v) {
    prefix(key);
    s_ += std::to_string(v);
  }
  void value(std::string_view key, int v) { value(key, static_cast<long>(v)); }
  // Milliseconds or seconds, rounded to 0.1 microsecond: timer noise, not data.
  void time(std::string_view key, double v) { value(key, std::round(v * 1e4) / 1e4); }

  const std::string& str() const { return s_; }

 private:
  void open(std::string_view key, char bracket) {
    prefix(key);
    s_ += bracket;
    first_.push_back(true);
  }
  void close(char bracket) {
    const bool empty = first_.back();
    first_.pop_back();
    if (!empty) newline();
    s_ += bracket;
  }
  void prefix(std::string_view key) {
    if (!first_.empty()) {
      if (!first_.back()) s_ += ',';
      first_.back() = false;
      newline();
    }
    if (!key.empty()) {
      string(key);
      s_ += ": ";
    }
  }
  void newline() {
    s_ += '\n';
    s_.append(2 * first_.size(), ' ');
  }
  void string(std::string_view v) {
    s_ += '"';
    for (const char c : v) {
      switch (c) {
        case '"':
          s_ += "\\\"";
          break;
        case '\\':
          s_ += "\\\\";
          break;
        case '\n':
          s_ += "\\n";
          break;
        case '\r':
          s_ += "\\r";
          break;
        case '\t':
          s_ += "\\t";
          break;
        default:
          if (static_cast<unsigned char>(c) < 0x20) {
            char buf[8];
            std::snprintf(buf, sizeof buf, "\\u%04x", static_cast<unsigned>(c));
            s_ += buf;
          } else {
            s_ += c;
          }
      }
    }
    s_ += '"';
  }
  void number(double v) {
    if (!std::isfinite(v)) {
      s_ += "null";
      return;
    }
    char buf[32];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    s_.append(buf, r.ptr);
  }

  std::string s_;
  std::vector<bool> first_;
};

// A brush sphere of an applied dab and the target edge length it refined to.
struct AppliedSphere {
  engine::BrushSphere sphere;
  float detail_size_world = 0.0f;
};

struct StrokeRecord {
  int line = 0;           // of its begin
  bool undoable = false;  // has an entry in the engine's history
  std::vector<AppliedSphere> spheres;
  engine::BrushSettings brush;
  std::vector<DrawDab> draw_dabs;  // one per applied sphere of a Draw stroke
};

struct DabTotals {
  engine::OperatorTimes times;
  std::uint64_t faces_split = 0, edges_split = 0, closure_faces = 0, edges_collapsed = 0,
                edges_flipped = 0;
};

// Measures of the stroked region: the live faces meeting any applied sphere of a stroke
// that is not undone.
struct RegionStats {
  std::uint64_t spheres = 0, faces = 0, chunks = 0, vertices_above_valence_9 = 0;
  std::uint64_t below_20 = 0, below_10 = 0;
  double area = 0.0;
  double max_incircle_radius = 0.0, max_ratio = 0.0, threshold_at_max = 0.0;
  std::vector<engine::FaceHandle> face_list;  // the region's faces, ascending
  engine::SurfaceReport surface;              // bends and intersections (measure_surface)
};

// `surface`: also measure bends and intersections (which need sound links)
RegionStats measure_region(const engine::AdaptiveMesh& am, const std::vector<StrokeRecord>& done,
                           bool surface) {
  const engine::TriMesh& m = am.mesh();
  RegionStats r;
  // threshold per face index of the last sphere the face meets; < 0: not in the region
  // note: iterate spheres in application order and faces by index; the report must not
  // depend on hash or address order
  std::vector<float> threshold(m.n_faces(), -1.0f);
  std::vector<engine::FaceHandle> hits;
  for (const StrokeRecord& stroke : done) {
    for (const AppliedSphere& s : stroke.spheres) {
      ++r.spheres;
      hits.clear();
      am.faces_in_sphere(s.sphere.center, s.sphere.radius_world, hits);
      const float t = engine::incircle_threshold(s.detail_size_world);
      for (const engine::FaceHandle f : hits) threshold[static_cast<std::size_t>(f.idx())] = t;
    }
  }

  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  std::vector<bool> vertex_seen(m.n_vertices(), false);
  std::vector<engine::ChunkId> chunk_ids;
  for (std::size_t i = 0; i < threshold.size(); ++i) {
    if (threshold[i] < 0.0f) continue;
    const engine::FaceHandle f(static_cast<int>(i));
    if (m.status(f).deleted()) continue;
    engine::Vec3 p[3];
    int n = 0;
    for (const auto v : m.fv_range(f)) {
      if (n < 3) p[n] = m.point(v);
      ++n;
      if (!vertex_seen[static_cast<std::size_t>(v.idx())]) {
        vertex_seen[static_cast<std::size_t>(v.idx())] = true;
        if (m.valence(v) > 9) ++r.vertices_above_valence_9;
      }
    }
    if (n != 3) continue;
    ++r.faces;
    r.face_list.push_back(f);
    r.area += 0.5 * static_cast<double>(engine::area_vector(p[0], p[1], p[2]).norm());
    const double radius = engine::incircle_radius(p[0], p[1], p[2]);
    const double ratio = threshold[i] > 0.0f ? radius / threshold[i] : 0.0;
    r.max_incircle_radius = std::max(r.max_incircle_radius, radius);
    if (ratio > r.max_ratio || r.faces == 1) {
      r.max_ratio = ratio;
      r.threshold_at_max = threshold[i];
    }
    const double angle = engine::min_angle(p[0], p[1], p[2]);
    if (angle < 20.0 * kDeg) ++r.below_20;
    if (angle < 10.0 * kDeg) ++r.below_10;
    chunk_ids.push_back(am.chunk_of(f));
  }
  std::sort(chunk_ids.begin(), chunk_ids.end());
  r.chunks = static_cast<std::uint64_t>(std::unique(chunk_ids.begin(), chunk_ids.end()) -
                                        chunk_ids.begin());
  if (surface) {
    engine::SurfaceOptions surface_options;
    surface_options.check_intersections = true;
    r.surface = engine::measure_surface(m, &r.face_list, surface_options);
  }
  return r;
}

// Measures of every live face of `m` (a compacted mesh): the shape counts of the region
// (poles, small angles) and the surface report; all but the face count need sound links.
struct WholeStats {
  std::uint64_t faces = 0, vertices_above_valence_9 = 0, below_20 = 0, below_10 = 0;
  engine::SurfaceReport surface;
};

WholeStats measure_whole(const engine::TriMesh& m, bool sound) {
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  WholeStats w;
  w.faces = m.n_faces();
  if (!sound) return w;
  for (const engine::FaceHandle f : m.faces()) {
    const engine::FacePoints p = engine::face_points(m, f);
    const double angle = engine::min_angle(p.p[0], p.p[1], p.p[2]);
    if (angle < 20.0 * kDeg) ++w.below_20;
    if (angle < 10.0 * kDeg) ++w.below_10;
  }
  for (const engine::VertexHandle v : m.vertices())
    if (m.valence(v) > 9) ++w.vertices_above_valence_9;
  engine::SurfaceOptions surface_options;
  surface_options.check_intersections = true;
  w.surface = engine::measure_surface(m, nullptr, surface_options);
  return w;
}

// The surface fields shared by the stroked region and the whole mesh.
void write_surface(JsonWriter& j, const engine::SurfaceReport& s) {
  j.value("interior_edges", static_cast<std::uint64_t>(s.interior_edges));
  j.value("bends_over_30", static_cast<std::uint64_t>(s.bends_over_30));
  j.value("bends_over_60", static_cast<std::uint64_t>(s.bends_over_60));
  j.value("bends_over_90", static_cast<std::uint64_t>(s.bends_over_90));
  j.value("bends_over_30_pct", s.interior_edges ? 100.0 * static_cast<double>(s.bends_over_30) /
                                                      static_cast<double>(s.interior_edges)
                                                : 0.0);
  j.value("max_bend_deg", s.max_bend_deg);
  j.value("intersecting_pairs", static_cast<std::uint64_t>(s.intersecting_pairs));
}

std::string hex64(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

// Mean, median, 95th percentile (nearest rank) and max of `v` (sorted in place).
struct Summary {
  double mean = 0, median = 0, p95 = 0, max = 0;
};
Summary summarize(std::vector<double>& v) {
  Summary s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  double sum = 0;
  for (const double x : v) sum += x;
  const std::size_t n = v.size();
  s.mean = sum / static_cast<double>(n);
  s.median = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  const std::size_t rank = static_cast<std::size_t>(std::ceil(0.95 * static_cast<double>(n)));
  s.p95 = v[std::max<std::size_t>(rank, 1) - 1];
  s.max = v.back();
  return s;
}

}  // namespace

int run_replay(const ReplayOptions& options, std::ostream& out, std::ostream& err) {
  const Clock::time_point start = Clock::now();

  // inputs: both are read and validated before any engine work
  engine::TriMesh base;
  if (auto s = adapter::build_base_mesh(options.bases, base); !s) {
    err << s.message() << "\n";
    return 2;
  }
  wire::StrokeFile strokes;
  if (options.strokes_path.empty()) {
    err << "no stroke file given (--strokes FILE)\n";
    return 2;
  }
  if (auto s = adapter::read_stroke_file(options.strokes_path, strokes); !s) {
    err << s.message() << "\n";
    return 2;
  }

  const engine::InvariantReport before = engine::check_invariants(base);
  // the groove's cross-section is measured against a plane or sphere base kept as it was
  const std::optional<ProfileBase> profile_base =
      options.stats ? detect_profile_base(base) : std::nullopt;
  const engine::TriMesh unsculpted = profile_base ? base : engine::TriMesh();
  engine::Sculptor sculptor{engine::AdaptiveMesh(std::move(base))};
  const std::size_t faces_before = sculptor.mesh().n_live_faces();
  const std::size_t vertices_before = sculptor.mesh().n_live_vertices();

  // the strokes whose spheres make the stroked region: done (applied, not undone, in
  // application order) and undone (redoable, newest last)
  std::vector<StrokeRecord> done, undone;
  StrokeRecord current;
  std::vector<double> dab_ms;
  dab_ms.reserve(strokes.events.size());
  std::uint64_t dabs_applied = 0;
  DabTotals totals;
  engine::DabResult result;

  const auto fail = [&](int line, const engine::Status& s) {
    err << adapter::at_line(strokes.path, line, s).message() << "\n";
    return 2;
  };
  // note: end_stroke adds an undo step only when the stroke changed the mesh; a no-op
  // stroke (every ray missed, nothing moved) stays applied but is not undoable, so the
  // region stacks follow the history the engine reports, not the event names
  const auto close_stroke = [&]() -> engine::Status {
    const std::size_t undo_before = sculptor.undo_depth(), redo_before = sculptor.redo_depth();
    const std::size_t bytes_before = sculptor.history_bytes();
    if (auto s = sculptor.end_stroke(); !s) return s;
    // a push empties the redo stack and grows the undo stack or its bytes (when the budget
    // drops the oldest stroke in exchange); a no-op leaves the history as it was
    current.undoable = (redo_before > 0 && sculptor.redo_depth() == 0) ||
                       sculptor.undo_depth() != undo_before ||
                       sculptor.history_bytes() != bytes_before;
    if (current.undoable) undone.clear();
    done.push_back(std::move(current));
    current = StrokeRecord{};
    return engine::Status::ok();
  };
  // undo moves the newest undoable stroke to the redo stack; redo moves it back
  const auto undo_region = [&] {
    for (auto it = done.rbegin(); it != done.rend(); ++it) {
      if (!it->undoable) continue;
      undone.push_back(std::move(*it));
      done.erase(std::next(it).base());
      return;
    }
  };

  // the serve loop's checkpoint rule (session.h), on the count of applied events
  std::uint64_t applied_events = 0, rebased_at = 0;
  const auto after_event = [&]() -> engine::Status {
    ++applied_events;
    if (options.checkpoint_every == 0 || sculptor.in_stroke() ||
        applied_events - rebased_at < options.checkpoint_every)
      return engine::Status::ok();
    rebased_at = applied_events;
    return sculptor.rebase();
  };

  for (const wire::StrokeFileEvent& ev : strokes.events) {
    const v1::StrokeEvent& e = ev.event;
    switch (e.event_case()) {
      case v1::StrokeEvent::kBegin: {
        engine::BrushSettings brush;
        if (auto s = adapter::to_engine(e.begin(), brush); !s) return fail(ev.line, s);
        if (auto s = sculptor.begin_stroke(brush); !s) return fail(ev.line, s);
        current = StrokeRecord{};
        current.line = ev.line;
        current.brush = brush;
        break;
      }
      case v1::StrokeEvent::kDab: {
        engine::Dab dab;
        if (auto s = adapter::to_engine(e.dab(), dab); !s) return fail(ev.line, s);
        const Clock::time_point t0 = Clock::now();
        const engine::Status s = sculptor.dab(dab, &result);
        const Clock::time_point t1 = Clock::now();
        if (!s) return fail(ev.line, s);
        dab_ms.push_back(ms_between(t0, t1));
        totals.times += result.times;  // a ray that missed still spent its pick
        if (!result.applied) break;
        ++dabs_applied;
        for (const engine::BrushSphere& sphere : result.spheres) {
          current.spheres.push_back({sphere, result.detail_size_world});
          if (current.brush.tool == engine::BrushTool::kDraw)
            current.draw_dabs.push_back(
                {sphere.center, sphere.radius_world,
                 (current.brush.invert ? -1.0f : 1.0f) * engine::kDrawDepth * sphere.radius_world *
                     current.brush.strength * dab.pressure});
        }
        totals.faces_split += result.subdivide.faces_split;
        totals.edges_split += result.subdivide.edges_split;
        totals.closure_faces += result.subdivide.closure_faces;
        totals.edges_collapsed += result.decimate.edges_collapsed;
        totals.edges_flipped += result.flip.edges_flipped;
        break;
      }
      case v1::StrokeEvent::kEnd:
        if (auto s = close_stroke(); !s) return fail(ev.line, s);
        break;
      case v1::StrokeEvent::kUndo:
        if (auto s = sculptor.undo(); !s) return fail(ev.line, s);
        undo_region();
        break;
      case v1::StrokeEvent::kRedo:
        if (auto s = sculptor.redo(); !s) return fail(ev.line, s);
        if (!undone.empty()) {
          done.push_back(std::move(undone.back()));
          undone.pop_back();
        }
        break;
      case v1::StrokeEvent::EVENT_NOT_SET:
        break;  // rejected by the reader
    }
    if (auto s = after_event(); !s) return fail(ev.line, s);
  }
  if (sculptor.in_stroke()) {
    err << strokes.path << ":" << current.line
        << ": warning: stroke is not ended by the end of the file; ending it\n";
    if (auto s = close_stroke(); !s) return fail(current.line, s);
    if (auto s = after_event(); !s) return fail(current.line, s);
  }

  // result: the exported mesh is written and checked
  const engine::AdaptiveMesh& am = sculptor.mesh();
  const engine::TriMesh result_mesh = am.export_mesh();
  engine::InvariantOptions after_options;
  after_options.expected_euler = before.euler_characteristic;
  after_options.expect_closed = before.boundary_edges == 0;
  const engine::InvariantReport after = engine::check_invariants(result_mesh, after_options);
  if (!options.out_path.empty()) {
    if (auto s = engine::write_mesh(options.out_path, result_mesh); !s) {
      err << s.message() << "\n";
      return 1;
    }
  }

  // report
  const std::size_t n_dabs = dab_ms.size();
  const double per_dab = n_dabs > 0 ? 1.0 / static_cast<double>(n_dabs) : 0.0;
  std::vector<double> sorted_ms = dab_ms;
  const Summary ms = summarize(sorted_ms);

  JsonWriter j;
  j.begin_object();
  j.begin_array("base");
  for (const std::string& b : options.bases) j.value({}, b);
  j.end_array();
  j.value("strokes", strokes.path);
  j.value("events", static_cast<std::uint64_t>(strokes.events.size()));
  j.value("faces_before", static_cast<std::uint64_t>(faces_before));
  j.value("vertices_before", static_cast<std::uint64_t>(vertices_before));
  j.value("faces_after", static_cast<std::uint64_t>(am.n_live_faces()));
  j.value("vertices_after", static_cast<std::uint64_t>(am.n_live_vertices()));
  j.value("dabs", static_cast<std::uint64_t>(n_dabs));
  j.value("dabs_applied", dabs_applied);
  j.begin_object("ms_per_dab");
  j.time("mean", ms.mean);
  j.time("median", ms.median);
  j.time("p95", ms.p95);
  j.time("max", ms.max);
  j.end_object();

  if (options.stats) {
    const engine::OperatorTimes& t = totals.times;
    j.begin_object("operators_ms");
    j.time("pick", t.pick_ms * per_dab);
    j.time("domain", t.domain_ms * per_dab);
    j.time("sculpt", t.sculpt_ms * per_dab);
    j.time("subdivide", t.subdivide_ms * per_dab);
    j.time("decimate", t.decimate_ms * per_dab);
    j.time("flip", t.flip_ms * per_dab);
    j.time("relax", t.relax_ms * per_dab);
    j.time("normals", t.normals_ms * per_dab);
    j.time("chunks", t.chunks_ms * per_dab);
    j.end_object();

    j.begin_object("counts");
    j.value("faces_split", totals.faces_split);
    j.value("edges_split", totals.edges_split);
    j.value("closure_faces", totals.closure_faces);
    j.value("edges_collapsed", totals.edges_collapsed);
    j.value("edges_flipped", totals.edges_flipped);
    j.end_object();

    const Clock::time_point stats_start = Clock::now();
    // note: the surface measures walk the links; a mesh the check found broken gets none
    const bool sound = after.broken_links == 0 && after.deleted_elements_referenced == 0 &&
                       after.deleted_faces_referenced == 0 && after.non_triangles == 0;
    const RegionStats r = measure_region(am, done, sound);
    const double faces = static_cast<double>(r.faces);
    j.begin_object("stroked_region");
    j.value("spheres", r.spheres);
    j.value("faces", r.faces);
    j.value("area", r.area);
    j.value("face_density", r.area > 0.0 ? faces / r.area : 0.0);
    j.value("max_incircle_radius", r.max_incircle_radius);
    j.value("incircle_threshold", r.threshold_at_max);
    j.value("max_incircle_ratio", r.max_ratio);
    j.value("within_detail", r.max_ratio <= 1.0 + 1e-4);
    j.value("min_angle_below_20_pct",
            r.faces ? 100.0 * static_cast<double>(r.below_20) / faces : 0.0);
    j.value("min_angle_below_10_pct",
            r.faces ? 100.0 * static_cast<double>(r.below_10) / faces : 0.0);
    j.value("vertices_above_valence_9", r.vertices_above_valence_9);
    j.value("chunks", r.chunks);
    if (sound) write_surface(j, r.surface);
    // Draw only, on a plane or a sphere: the groove against the profile its falloff predicts
    const bool draw_only =
        !done.empty() && std::all_of(done.begin(), done.end(), [](const auto& s) {
          return s.brush.tool == engine::BrushTool::kDraw;
        });
    if (sound && profile_base && draw_only) {
      std::vector<DrawDab> dabs;
      for (const StrokeRecord& stroke : done)
        dabs.insert(dabs.end(), stroke.draw_dabs.begin(), stroke.draw_dabs.end());
      const ProfileError e =
          measure_draw_profile(unsculpted, *profile_base, am.mesh(), r.face_list, dabs);
      j.begin_object("draw_profile");
      j.value("base", profile_base->kind == ProfileBase::Kind::kPlane ? "plane" : "sphere");
      j.value("vertices", e.vertices);
      j.value("peak_height", e.peak_height);
      j.value("max_error", e.max_error);
      j.value("rms_error", e.rms_error);
      j.value("max_error_pct_of_peak",
              e.peak_height > 0.0 ? 100.0 * e.max_error / e.peak_height : 0.0);
      j.value("rms_error_pct_of_peak",
              e.peak_height > 0.0 ? 100.0 * e.rms_error / e.peak_height : 0.0);
      j.end_object();
    }
    j.end_object();

    const WholeStats w = measure_whole(result_mesh, sound);
    const double whole_faces = static_cast<double>(w.faces);
    j.begin_object("whole_mesh");
    j.value("faces", w.faces);
    if (sound) {
      j.value("min_angle_below_20_pct",
              w.faces ? 100.0 * static_cast<double>(w.below_20) / whole_faces : 0.0);
      j.value("min_angle_below_10_pct",
              w.faces ? 100.0 * static_cast<double>(w.below_10) / whole_faces : 0.0);
      j.value("vertices_above_valence_9", w.vertices_above_valence_9);
      write_surface(j, w.surface);
    }
    j.end_object();
    j.time("seconds_stats", ms_between(stats_start, Clock::now()) / 1000.0);
  }

  j.begin_object("invariants");
  j.value("ok", after.ok);
  j.value("ok_before", before.ok);
  j.value("euler_before", before.euler_characteristic);
  j.value("euler_after", after.euler_characteristic);
  j.value("n_problems", static_cast<std::uint64_t>(after.n_problems));
  j.begin_array("problems");
  for (std::size_t i = 0; i < after.problems.size() && i < 20; ++i) j.value({}, after.problems[i]);
  j.end_array();
  j.end_object();
  j.value("fingerprint", hex64(am.fingerprint()));
  j.time("seconds_total", ms_between(start, Clock::now()) / 1000.0);
  j.end_object();
  out << j.str() << "\n";
  out.flush();
  return 0;
}

}  // namespace sculpt::replay
