// Engine benchmarks: the per-dab hot path of engine::Sculptor (docs/benchmarks.md).
//
// Every case applies the standard stroke (tests/data/standard.jsonl: Draw, radius 0.1,
// strength 0.5, constant detail 0.01, 128 dabs along a meridian arc of the unit sphere) to a
// fresh Sculptor. Building the base mesh, the AdaptiveMesh and the Sculptor, and tearing
// them down, are excluded from the timing (PauseTiming, and manual time that sums only the
// Sculptor::dab calls). The iteration time is therefore "dab time of one stroke"; the
// per-dab figures are counters:
//   ms_per_dab_mean    mean wall time of one dab() call over the stroke
//   ms_per_dab_median  median over the stroke's dabs, then the median across iterations
//   ms_per_dab_max     slowest dab of the stroke (median across iterations)
//   cpu_ms_per_dab_*   the same in thread CPU time (steadier on a busy machine)
//   op_*_ms            mean per-dab time of each pipeline stage (DabResult::times)
//   end_stroke_ms      Sculptor::end_stroke (not in the iteration time)
//   faces_after        live faces after the stroke (deterministic: equal in every iteration)
//
// A second mode, not Google Benchmark, runs one scenario once and prints one line per
// stroke in the meshoptimizer style (and one per dab with --per-dab):
//   sculpt_bench --scenario=standard|untouched:N|dense|passes [--per-dab]

#include <benchmark/benchmark.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "adapter/base_mesh.h"
#include "adapter/events.h"
#include "engine/brush.h"
#include "engine/errors.h"
#include "engine/mesh/adaptive_mesh.h"
#include "engine/mesh/trimesh.h"
#include "engine/pipeline.h"
#include "engine/sculptor.h"

namespace {

using namespace sculpt;
using Clock = std::chrono::steady_clock;

constexpr const char* kStandardStrokePath = SCULPT_TEST_DATA_DIR "/standard.jsonl";
constexpr float kDenseDetail = 0.005f;

// --- the stroke ---------------------------------------------------------------------

struct Stroke {
  engine::BrushSettings brush;
  std::vector<engine::Dab> dabs;
  std::string source;  // where it came from, for the scenario mode's header line
};

// The standard stroke as tests/data/standard.jsonl describes it, generated in code: Draw,
// radius 0.1, strength 0.5, pressure 1, constant detail 0.01, 128 surface-point dabs at
// a_i = (i - 63.5) * 0.02 rad, position (sin a, 0, cos a), normal = position.
Stroke generate_standard_stroke() {
  Stroke s;
  s.brush.tool = engine::BrushTool::kDraw;
  s.brush.radius_world = 0.1f;
  s.brush.strength = 0.5f;
  s.brush.detail_mode = engine::DetailMode::kConstant;
  s.brush.detail_size = 0.01f;
  for (int i = 0; i < 128; ++i) {
    const double a = (i - 63.5) * 0.02;
    engine::Dab d;
    d.kind = engine::Dab::Kind::kSurfacePoint;
    d.position =
        engine::Vec3(static_cast<float>(std::sin(a)), 0.0f, static_cast<float>(std::cos(a)));
    d.direction = d.position;
    d.pressure = 1.0f;
    s.dabs.push_back(d);
  }
  s.source = "generated (standard.jsonl not found)";
  return s;
}

// The first stroke of the file at `path` (its begin and the dabs up to its end); nullopt
// when the file is missing, malformed or holds no stroke.
std::optional<Stroke> load_stroke(const std::string& path) {
  if (!std::filesystem::exists(path)) return std::nullopt;
  wire::StrokeFile file;
  if (auto st = adapter::read_stroke_file(path, file); !st) {
    std::fprintf(stderr, "sculpt_bench: %s\n", st.message().c_str());
    return std::nullopt;
  }
  Stroke s;
  bool begun = false;
  for (const wire::StrokeFileEvent& ev : file.events) {
    const v1::StrokeEvent& e = ev.event;
    if (e.event_case() == v1::StrokeEvent::kBegin && !begun) {
      if (!adapter::to_engine(e.begin(), s.brush)) return std::nullopt;
      begun = true;
    } else if (e.event_case() == v1::StrokeEvent::kDab && begun) {
      engine::Dab d;
      if (!adapter::to_engine(e.dab(), d)) return std::nullopt;
      s.dabs.push_back(d);
    } else if (e.event_case() == v1::StrokeEvent::kEnd && begun) {
      break;
    }
  }
  if (!begun || s.dabs.empty()) return std::nullopt;
  s.source = path;
  return s;
}

const Stroke& standard_stroke() {
  static const Stroke stroke = [] {
    if (std::optional<Stroke> s = load_stroke(kStandardStrokePath)) return *s;
    return generate_standard_stroke();
  }();
  return stroke;
}

Stroke with_detail(Stroke s, float detail_size) {
  s.brush.detail_size = detail_size;
  return s;
}

// --- base meshes --------------------------------------------------------------------

// The base mesh of `specs`, built once and kept until a different one is asked for (one
// slot: the 1.3M-face mesh is large, and the cases run one after another). Per iteration
// the caller copies it; the copy is outside the timing.
const engine::TriMesh* cached_base(const std::vector<std::string>& specs, std::string* error) {
  static std::string key;
  static std::optional<engine::TriMesh> mesh;
  std::string k;
  for (const std::string& s : specs) k += s + ";";
  if (mesh && key == k) return &*mesh;
  mesh.reset();
  engine::TriMesh m;
  if (auto st = adapter::build_base_mesh(specs, m); !st) {
    *error = st.message();
    return nullptr;
  }
  mesh.emplace(std::move(m));
  key = k;
  return &*mesh;
}

// --- one stroke ---------------------------------------------------------------------

struct StrokeRun {
  std::vector<double> dab_ms;      // wall time of each Sculptor::dab call
  std::vector<double> dab_cpu_ms;  // thread CPU time of each Sculptor::dab call
  engine::OperatorTimes ops;       // summed over the dabs
  double pipeline_ms = 0;          // summed DabResult::total_ms
  double end_stroke_ms = 0;
  std::size_t faces_before = 0, faces_after = 0;
  std::size_t dabs_applied = 0;
  bool converged = true;  // every dab's subdivision converged
};

double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// CPU time of the calling thread, milliseconds. note: on a shared 2-core machine the wall
// time of a dab includes waiting for a core; the thread's CPU time does not, so it is the
// steadier figure when the load average is above the core count.
double thread_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

// Applies `stroke` (begin, every dab, end) to `sculptor`, timing each dab. `on_dab`, when
// set, sees every dab's result (the scenario mode prints them).
template <typename OnDab>
engine::Status run_stroke(engine::Sculptor& sculptor, const Stroke& stroke,
                          engine::DabResult& result, StrokeRun& run, OnDab&& on_dab) {
  run = StrokeRun{};
  run.dab_ms.reserve(stroke.dabs.size());
  run.dab_cpu_ms.reserve(stroke.dabs.size());
  run.faces_before = sculptor.mesh().n_live_faces();
  if (auto st = sculptor.begin_stroke(stroke.brush); !st) return st;
  for (const engine::Dab& d : stroke.dabs) {
    const double c0 = thread_cpu_ms();
    const Clock::time_point t0 = Clock::now();
    const engine::Status st = sculptor.dab(d, &result);
    const Clock::time_point t1 = Clock::now();
    const double c1 = thread_cpu_ms();
    if (!st) return st;
    const double ms = ms_between(t0, t1);
    run.dab_ms.push_back(ms);
    run.dab_cpu_ms.push_back(c1 - c0);
    run.ops += result.times;
    run.pipeline_ms += result.total_ms;
    if (result.applied) ++run.dabs_applied;
    if (!result.subdivide.converged) run.converged = false;
    on_dab(result, ms, c1 - c0, sculptor.mesh().n_live_faces());
  }
  const Clock::time_point t0 = Clock::now();
  if (auto st = sculptor.end_stroke(); !st) return st;
  run.end_stroke_ms = ms_between(t0, Clock::now());
  run.faces_after = sculptor.mesh().n_live_faces();
  return engine::Status::ok();
}

engine::Status run_stroke(engine::Sculptor& sculptor, const Stroke& stroke,
                          engine::DabResult& result, StrokeRun& run) {
  return run_stroke(sculptor, stroke, result, run,
                    [](const engine::DabResult&, double, double, std::size_t) {});
}

// --- statistics ---------------------------------------------------------------------

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  if (v.size() % 2 == 1) return v[mid];
  const double hi = v[mid];
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + mid));
}

double sum(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return s;
}

double mean(const std::vector<double>& v) { return v.empty() ? 0.0 : sum(v) / v.size(); }

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t i = std::min(v.size() - 1, static_cast<std::size_t>(p * (v.size() - 1) + 0.5));
  return v[i];
}

// Per-iteration figures of one stroke, aggregated across iterations at the end.
struct StrokeStats {
  std::vector<double> mean_ms, median_ms, p90_ms, max_ms, pipeline_ms, end_ms;
  std::vector<double> cpu_mean_ms, cpu_median_ms, cpu_max_ms;
  std::vector<engine::OperatorTimes> ops;  // per-dab means
  std::size_t faces_before = 0, faces_after = 0, dabs = 0, dabs_applied = 0;
  bool faces_stable = true;  // faces_after equal in every iteration
  bool converged = true;

  void add(const StrokeRun& r) {
    if (!mean_ms.empty() && faces_after != r.faces_after) faces_stable = false;
    const double n = std::max<std::size_t>(r.dab_ms.size(), 1);
    mean_ms.push_back(mean(r.dab_ms));
    median_ms.push_back(median(r.dab_ms));
    p90_ms.push_back(percentile(r.dab_ms, 0.9));
    max_ms.push_back(r.dab_ms.empty() ? 0.0 : *std::max_element(r.dab_ms.begin(), r.dab_ms.end()));
    cpu_mean_ms.push_back(mean(r.dab_cpu_ms));
    cpu_median_ms.push_back(median(r.dab_cpu_ms));
    cpu_max_ms.push_back(
        r.dab_cpu_ms.empty() ? 0.0 : *std::max_element(r.dab_cpu_ms.begin(), r.dab_cpu_ms.end()));
    pipeline_ms.push_back(r.pipeline_ms / n);
    end_ms.push_back(r.end_stroke_ms);
    engine::OperatorTimes o = r.ops;
    for (double* t : {&o.pick_ms, &o.domain_ms, &o.sculpt_ms, &o.subdivide_ms, &o.decimate_ms,
                      &o.flip_ms, &o.relax_ms, &o.normals_ms, &o.chunks_ms}) {
      *t /= n;
    }
    ops.push_back(o);
    faces_before = r.faces_before;
    faces_after = r.faces_after;
    dabs = r.dab_ms.size();
    dabs_applied = r.dabs_applied;
    converged = converged && r.converged;
  }
};

double median_of(const std::vector<engine::OperatorTimes>& v, double engine::OperatorTimes::*m) {
  std::vector<double> x;
  x.reserve(v.size());
  for (const engine::OperatorTimes& o : v) x.push_back(o.*m);
  return median(x);
}

// Counters of one stroke; `suffix` tells the passes apart ("" or "_pass2").
void report(benchmark::State& state, const StrokeStats& s, const std::string& suffix,
            bool with_ops) {
  auto& c = state.counters;
  // note: the mean is also the median across iterations, so a slow iteration (a busy
  // machine) does not move it; --benchmark_repetitions gives GB's own aggregates on top
  c["ms_per_dab_mean" + suffix] = median(s.mean_ms);
  c["ms_per_dab_median" + suffix] = median(s.median_ms);
  c["faces_after" + suffix] = static_cast<double>(s.faces_after);
  c["cpu_ms_per_dab_mean" + suffix] = median(s.cpu_mean_ms);
  c["cpu_ms_per_dab_median" + suffix] = median(s.cpu_median_ms);
  if (!with_ops) return;
  c["cpu_ms_per_dab_max"] = median(s.cpu_max_ms);
  c["ms_per_dab_p90"] = median(s.p90_ms);
  c["ms_per_dab_max"] = median(s.max_ms);
  c["pipeline_ms_per_dab"] = median(s.pipeline_ms);
  c["end_stroke_ms"] = median(s.end_ms);
  c["faces_added"] = static_cast<double>(s.faces_after) - static_cast<double>(s.faces_before);
  c["op_pick_ms"] = median_of(s.ops, &engine::OperatorTimes::pick_ms);
  c["op_domain_ms"] = median_of(s.ops, &engine::OperatorTimes::domain_ms);
  c["op_sculpt_ms"] = median_of(s.ops, &engine::OperatorTimes::sculpt_ms);
  c["op_subdivide_ms"] = median_of(s.ops, &engine::OperatorTimes::subdivide_ms);
  c["op_decimate_ms"] = median_of(s.ops, &engine::OperatorTimes::decimate_ms);
  c["op_flip_ms"] = median_of(s.ops, &engine::OperatorTimes::flip_ms);
  c["op_relax_ms"] = median_of(s.ops, &engine::OperatorTimes::relax_ms);
  c["op_normals_ms"] = median_of(s.ops, &engine::OperatorTimes::normals_ms);
  c["op_chunks_ms"] = median_of(s.ops, &engine::OperatorTimes::chunks_ms);
}

std::string label(const StrokeStats& s) {
  std::string l;
  if (s.dabs_applied != s.dabs) {
    l += std::to_string(s.dabs_applied) + "/" + std::to_string(s.dabs) + " dabs applied ";
  }
  if (!s.converged) l += "subdivision budget hit ";
  if (!s.faces_stable) l += "faces_after differs between iterations ";
  if (!l.empty()) l.pop_back();
  return l;
}

// --- the cases ----------------------------------------------------------------------

// Applies `stroke` to a fresh Sculptor on a copy of `specs`' base mesh, `passes` times in
// the same Sculptor, once per iteration; reports per pass.
void stroke_case(benchmark::State& state, const std::vector<std::string>& specs,
                 const Stroke& stroke, int passes) {
  std::string error;
  const engine::TriMesh* base = cached_base(specs, &error);
  if (!base) {
    state.SkipWithError(error.c_str());
    return;
  }
  std::vector<StrokeStats> stats(passes);
  engine::DabResult result;  // reused: the harness allocates nothing per dab
  StrokeRun run;
  std::optional<engine::Sculptor> sculptor;
  for (auto _ : state) {
    state.PauseTiming();
    sculptor.reset();
    sculptor.emplace(engine::AdaptiveMesh(engine::TriMesh(*base)));
    state.ResumeTiming();

    double dab_ms = 0;
    for (int p = 0; p < passes; ++p) {
      if (auto st = run_stroke(*sculptor, stroke, result, run); !st) {
        state.SkipWithError(st.message().c_str());
        break;
      }
      dab_ms += sum(run.dab_ms);
      stats[p].add(run);
    }
    state.SetIterationTime(dab_ms / 1000.0);
  }
  // note: the last Sculptor is torn down after the loop, outside the timing
  if (stats[0].mean_ms.empty()) return;

  if (passes == 1) {
    report(state, stats[0], "", /*with_ops=*/true);
    state.SetLabel(label(stats[0]));
  } else {
    std::string l;
    for (int p = 0; p < passes; ++p) {
      report(state, stats[p], "_pass" + std::to_string(p + 1), /*with_ops=*/false);
      if (std::string pl = label(stats[p]); !pl.empty()) {
        l += "pass" + std::to_string(p + 1) + ": " + pl + " ";
      }
    }
    state.SetLabel(l);
  }
  state.counters["dabs_per_stroke"] = static_cast<double>(stroke.dabs.size());
  state.counters["base_faces"] = static_cast<double>(stats[0].faces_before);
}

std::string untouched_spec(int level) { return "icosphere:" + std::to_string(level) + "@3,0,0"; }

// 1280-face icosphere, the standard stroke.
void BM_StandardStroke(benchmark::State& state) {
  stroke_case(state, {"icosphere:3"}, standard_stroke(), 1);
}
BENCHMARK(BM_StandardStroke)->UseManualTime()->Unit(benchmark::kMillisecond)->Iterations(10);

// The same, plus a second component (icosphere:N at (3,0,0)) the brush never reaches: the
// per-dab cost must follow the brush, not the mesh (ms_per_dab_median flat in N).
void BM_StandardStrokeWithUntouchedComponent(benchmark::State& state) {
  const int level = static_cast<int>(state.range(0));
  stroke_case(state, {"icosphere:3", untouched_spec(level)}, standard_stroke(), 1);
}
BENCHMARK(BM_StandardStrokeWithUntouchedComponent)
    ->Arg(5)
    ->Arg(7)
    ->Arg(8)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->Iterations(5);

// A dense base (icosphere:7, 327,680 faces) and a finer detail (0.005): more faces per
// brush, the same stroke path.
void BM_DenseStroke(benchmark::State& state) {
  static const Stroke dense = with_detail(standard_stroke(), kDenseDetail);
  stroke_case(state, {"icosphere:7"}, dense, 1);
}
BENCHMARK(BM_DenseStroke)->UseManualTime()->Unit(benchmark::kMillisecond)->Iterations(3);

// Three passes of the standard stroke over the same region in one Sculptor: the first
// refines, the later ones mostly sculpt, relax and decimate what is already fine.
void BM_PassesRepeated(benchmark::State& state) {
  stroke_case(state, {"icosphere:3"}, standard_stroke(), 3);
}
BENCHMARK(BM_PassesRepeated)->UseManualTime()->Unit(benchmark::kMillisecond)->Iterations(3);

// --- scenario mode ------------------------------------------------------------------

void print_stroke_line(const char* name, int pass, const StrokeRun& r) {
  const engine::OperatorTimes& o = r.ops;
  std::printf(
      "%s%s%s: %zu faces => %zu faces in %.1f ms (%zu dabs: mean %.3f, median %.3f, p90 %.3f, "
      "max %.3f ms/dab; cpu mean %.3f, median %.3f ms/dab; end_stroke %.3f ms)\n",
      name, pass > 0 ? " pass " : "", pass > 0 ? std::to_string(pass).c_str() : "", r.faces_before,
      r.faces_after, sum(r.dab_ms), r.dab_ms.size(), mean(r.dab_ms), median(r.dab_ms),
      percentile(r.dab_ms, 0.9),
      r.dab_ms.empty() ? 0.0 : *std::max_element(r.dab_ms.begin(), r.dab_ms.end()),
      mean(r.dab_cpu_ms), median(r.dab_cpu_ms), r.end_stroke_ms);
  std::printf(
      "  operators, ms total: pick %.1f, domain %.1f, sculpt %.1f, subdivide %.1f, decimate "
      "%.1f, flip %.1f, relax %.1f, normals %.1f, chunks %.1f (pipeline %.1f)\n",
      o.pick_ms, o.domain_ms, o.sculpt_ms, o.subdivide_ms, o.decimate_ms, o.flip_ms, o.relax_ms,
      o.normals_ms, o.chunks_ms, r.pipeline_ms);
}

// Runs one scenario once, outside Google Benchmark. Returns the process exit code.
int run_scenario(std::string_view name, bool per_dab) {
  std::vector<std::string> specs = {"icosphere:3"};
  Stroke stroke = standard_stroke();
  int passes = 1;
  if (name == "standard") {
  } else if (name.rfind("untouched:", 0) == 0) {
    specs.push_back(untouched_spec(std::atoi(std::string(name.substr(10)).c_str())));
  } else if (name == "dense") {
    specs = {"icosphere:7"};
    stroke.brush.detail_size = kDenseDetail;
  } else if (name == "passes") {
    passes = 3;
  } else {
    std::fprintf(stderr,
                 "sculpt_bench: unknown scenario '%.*s' (standard, untouched:N, dense, passes)\n",
                 static_cast<int>(name.size()), name.data());
    return 2;
  }
  std::printf("stroke: %s (%zu dabs, detail %g)\nbase:", stroke.source.c_str(), stroke.dabs.size(),
              stroke.brush.detail_size);
  for (const std::string& s : specs) std::printf(" %s", s.c_str());
  std::printf("\n");

  const Clock::time_point t0 = Clock::now();
  engine::TriMesh base;
  if (auto st = adapter::build_base_mesh(specs, base); !st) {
    std::fprintf(stderr, "sculpt_bench: %s\n", st.message().c_str());
    return 2;
  }
  const Clock::time_point t1 = Clock::now();
  engine::Sculptor sculptor{engine::AdaptiveMesh(std::move(base))};
  const Clock::time_point t2 = Clock::now();
  std::printf("setup: base mesh %.1f ms, AdaptiveMesh + Sculptor %.1f ms, %zu faces\n",
              ms_between(t0, t1), ms_between(t1, t2), sculptor.mesh().n_live_faces());

  engine::DabResult result;
  StrokeRun run;
  for (int p = 1; p <= passes; ++p) {
    int i = 0;
    const auto on_dab = [&](const engine::DabResult& r, double ms, double cpu_ms,
                            std::size_t faces) {
      if (per_dab) {
        std::printf(
            "  dab %3d: %8zu faces, %.3f ms (cpu %.3f; domain %zu faces; split %zu, "
            "collapsed %zu, flipped %zu) ms: domain %.2f sculpt %.2f subdivide %.2f decimate "
            "%.2f flip %.2f relax %.2f normals %.2f chunks %.2f\n",
            i, faces, ms, cpu_ms, r.domain_faces, r.subdivide.faces_split,
            r.decimate.edges_collapsed, r.flip.edges_flipped, r.times.domain_ms, r.times.sculpt_ms,
            r.times.subdivide_ms, r.times.decimate_ms, r.times.flip_ms, r.times.relax_ms,
            r.times.normals_ms, r.times.chunks_ms);
      }
      ++i;
    };
    if (auto st = run_stroke(sculptor, stroke, result, run, on_dab); !st) {
      std::fprintf(stderr, "sculpt_bench: %s\n", st.message().c_str());
      return 2;
    }
    print_stroke_line(std::string(name).c_str(), passes > 1 ? p : 0, run);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::optional<std::string> scenario;
  bool per_dab = false;
  std::vector<char*> rest;
  for (int i = 0; i < argc; ++i) {
    const std::string_view a = argv[i];
    if (a.rfind("--scenario=", 0) == 0) {
      scenario = std::string(a.substr(11));
    } else if (a == "--per-dab") {
      per_dab = true;
    } else {
      rest.push_back(argv[i]);
    }
  }
  if (scenario) return run_scenario(*scenario, per_dab);

  int n = static_cast<int>(rest.size());
  benchmark::Initialize(&n, rest.data());
  if (benchmark::ReportUnrecognizedArguments(n, rest.data())) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
