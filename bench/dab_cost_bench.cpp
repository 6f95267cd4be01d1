// The dab cost model's calibration and its error (session/dab_cost.h, docs/benchmarks.md,
// "Dab cost model"). Not Google Benchmark: one run prints
//   1. per tool and radius/detail ratio, the measured mean engine time of a short stroke's
//      dabs and the model's estimate, then per tool the least-squares line
//      ms = fixed + per_kcell x cells / 1000 that session/dab_cost.cpp should hold;
//   2. the model's error on the standard stroke (tests/data/standard.jsonl on icosphere:3)
//      and on the flood's dabs (Smooth, radius 1.5, detail 0.02 on icosphere:5, and the
//      radius 0.8 that the default 50 ms bound still admits), both raw and with the
//      per-participant correction a session applies (WorkBudget).
//
//   sculpt_dab_cost_bench [--quick]   (--quick: fewer cases, for a smoke run)

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

#include "adapter/base_mesh.h"
#include "adapter/events.h"
#include "engine/sculptor.h"
#include "session/dab_cost.h"
#include "session/work_budget.h"
#include "wire/stroke_file.h"

namespace {

using namespace sculpt;
using Clock = std::chrono::steady_clock;

constexpr const char* kStandardStrokePath = SCULPT_TEST_DATA_DIR "/standard.jsonl";

struct Stroke {
  engine::BrushSettings brush;
  std::vector<engine::Dab> dabs;
};

engine::Dab surface_dab(double lon, double lat) {
  engine::Dab d;
  d.kind = engine::Dab::Kind::kSurfacePoint;
  d.position = engine::Vec3(static_cast<float>(std::cos(lat) * std::cos(lon)),
                            static_cast<float>(std::sin(lat)),
                            static_cast<float>(std::cos(lat) * std::sin(lon)));
  d.direction = d.position;
  return d;
}

// `n` dabs along a circle of latitude a fifth of a radius apart (a stroke's usual spacing).
Stroke arc_stroke(engine::BrushTool tool, float radius, float detail, int n) {
  Stroke s;
  s.brush.tool = tool;
  s.brush.radius_world = radius;
  s.brush.strength = 0.5f;
  s.brush.detail_size = detail;
  for (int i = 0; i < n; ++i) s.dabs.push_back(surface_dab(i * radius / 5.0, 0.1));
  return s;
}

bool load_standard(Stroke& s) {
  wire::StrokeFile file;
  if (!adapter::read_stroke_file(kStandardStrokePath, file)) return false;
  for (const wire::StrokeFileEvent& ev : file.events) {
    if (ev.event.has_begin() && !adapter::to_engine(ev.event.begin(), s.brush)) return false;
    if (ev.event.has_dab()) {
      engine::Dab d;
      if (!adapter::to_engine(ev.event.dab(), d)) return false;
      s.dabs.push_back(d);
    }
  }
  return !s.dabs.empty();
}

// Engine ms of each dab of `stroke` on a fresh `base`.
std::vector<double> measure(const std::string& base, const Stroke& stroke) {
  engine::TriMesh mesh;
  if (!adapter::build_base_mesh({base}, mesh)) {
    std::fprintf(stderr, "cannot build %s\n", base.c_str());
    std::exit(1);
  }
  engine::Sculptor sculptor{engine::AdaptiveMesh(std::move(mesh))};
  if (!sculptor.begin_stroke(stroke.brush)) std::exit(1);
  std::vector<double> ms;
  for (const engine::Dab& d : stroke.dabs) {
    const auto t0 = Clock::now();
    if (!sculptor.dab(d)) std::exit(1);
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
  }
  return ms;
}

double mean(const std::vector<double>& v) {
  double sum = 0;
  for (double x : v) sum += x;
  return v.empty() ? 0.0 : sum / static_cast<double>(v.size());
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Estimated vs measured over one stroke, raw and with a session's correction.
void report_error(const char* name, const std::string& base, const Stroke& stroke) {
  const std::vector<double> ms = measure(base, stroke);
  session::WorkBudget budget(session::WorkLimits{});
  double est_sum = 0, corr_sum = 0, meas_sum = 0;
  std::vector<double> raw_err, corr_err;
  for (std::size_t i = 0; i < ms.size(); ++i) {
    const double est = session::estimate_dab_ms(stroke.brush, stroke.dabs[i]);
    const double corr = budget.corrected(est);
    budget.admit(0, Clock::now());
    budget.settle(0, est, ms[i]);
    est_sum += est;
    corr_sum += corr;
    meas_sum += ms[i];
    raw_err.push_back(std::abs(est - ms[i]) / ms[i]);
    corr_err.push_back(std::abs(corr - ms[i]) / ms[i]);
  }
  std::printf(
      "%s: %zu dabs, measured %.2f ms/dab (median %.2f); model %.2f ms/dab (sum %+.0f%%, median "
      "|error| %.0f%% per dab); corrected %.2f ms/dab (sum %+.0f%%, median |error| %.0f%%), "
      "final correction %.2f\n",
      name, ms.size(), meas_sum / ms.size(), median(ms), est_sum / ms.size(),
      100.0 * (est_sum / meas_sum - 1.0), 100.0 * median(raw_err), corr_sum / ms.size(),
      100.0 * (corr_sum / meas_sum - 1.0), 100.0 * median(corr_err), budget.correction());
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::string_view(argv[1]) == "--quick";
  struct Tool {
    engine::BrushTool tool;
    const char* name;
  };
  const std::vector<Tool> tools = {
      {engine::BrushTool::kDraw, "draw"},           {engine::BrushTool::kClay, "clay"},
      {engine::BrushTool::kCrease, "crease"},       {engine::BrushTool::kSmooth, "smooth"},
      {engine::BrushTool::kInflate, "inflate"},     {engine::BrushTool::kFlatten, "flatten"},
      {engine::BrushTool::kPinch, "pinch"},         {engine::BrushTool::kGrab, "grab"},
      {engine::BrushTool::kSnakeHook, "snake_hook"}};
  struct Case {
    float radius, detail;
  };
  std::vector<Case> cases = {{0.2f, 0.04f}, {0.2f, 0.02f}, {0.2f, 0.01f}, {0.6f, 0.02f}};
  if (quick) cases = {{0.2f, 0.04f}, {0.2f, 0.02f}};
  const int dabs = quick ? 4 : 16;

  std::printf("tool        radius detail ratio  kcells  measured_ms  model_ms\n");
  for (const Tool& t : tools) {
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (const Case& c : cases) {
      const Stroke s = arc_stroke(t.tool, c.radius, c.detail, dabs);
      const double ms = mean(measure("icosphere:4", s));
      const double kcells = session::dab_cells(s.brush, c.detail) / 1000.0;
      const double model = session::estimate_dab_ms(s.brush, s.dabs[0]);
      std::printf("%-11s %6.2f %6.3f %5.0f %7.2f %12.2f %9.2f\n", t.name, c.radius, c.detail,
                  c.radius / c.detail, kcells, ms, model);
      sx += kcells;
      sy += ms;
      sxx += kcells * kcells;
      sxy += kcells * ms;
    }
    const double n = static_cast<double>(cases.size());
    const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    const double fixed = std::max(0.05, (sy - slope * sx) / n);
    std::printf("fit %-11s fixed %.2f ms, per_kcell %.3f ms\n", t.name, fixed, slope);
  }

  Stroke standard;
  if (!load_standard(standard)) {
    std::fprintf(stderr, "cannot read %s\n", kStandardStrokePath);
    return 1;
  }
  report_error("standard stroke (icosphere:3)", "icosphere:3", standard);
  Stroke flood;
  flood.brush.tool = engine::BrushTool::kSmooth;
  flood.brush.radius_world = 1.5f;
  flood.brush.strength = 1.0f;
  flood.brush.detail_size = 0.02f;
  for (int i = 0; i < (quick ? 4 : 40); ++i)
    flood.dabs.push_back(surface_dab(i * 0.7, std::sin(i * 1.3) * 1.2));
  report_error("flood dabs (smooth r1.5 d0.02, icosphere:5)", "icosphere:5", flood);
  // the flood test's dabs: the dearest Smooth the default 50 ms bound admits
  flood.brush.radius_world = 0.8f;
  report_error("flood test dabs (smooth r0.8 d0.02, icosphere:5)", "icosphere:5", flood);
  return 0;
}
