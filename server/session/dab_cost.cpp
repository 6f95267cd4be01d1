#include "session/dab_cost.h"

#include <cmath>
#include <numbers>

namespace sculpt::session {
namespace {

struct ToolCost {
  double fixed_ms;      // a dab that touches next to nothing
  double per_kcell_ms;  // per 1000 detail cells of brush area
};

// note: fitted by bench/dab_cost_bench.cpp on this 2-core machine (docs/benchmarks.md,
// "Dab cost model": 16-dab strokes a fifth of a radius apart on icosphere:4, ratios 5 to
// 30); refit there when the engine changes
ToolCost tool_cost(engine::BrushTool tool) {
  switch (tool) {
    case engine::BrushTool::kDraw:
      return {0.93, 10.06};
    case engine::BrushTool::kClay:
      return {0.05, 9.73};
    case engine::BrushTool::kCrease:
      return {2.78, 27.66};
    case engine::BrushTool::kSmooth:
      return {0.20, 9.61};
    case engine::BrushTool::kInflate:
      return {0.05, 27.17};
    case engine::BrushTool::kFlatten:
      return {0.53, 8.90};
    case engine::BrushTool::kPinch:
      return {0.15, 28.00};
    case engine::BrushTool::kGrab:
      return {0.05, 43.65};
    case engine::BrushTool::kSnakeHook:
      return {0.05, 29.22};
  }
  return {2.78, 43.65};  // unknown: the dearest of each
}

int copies(const engine::BrushSettings& brush) {
  return (brush.mirror[0] ? 2 : 1) * (brush.mirror[1] ? 2 : 1) * (brush.mirror[2] ? 2 : 1);
}

}  // namespace

float dab_detail_world(const engine::BrushSettings& brush, const engine::Dab& dab) {
  switch (brush.detail_mode) {
    case engine::DetailMode::kConstant:
      return brush.detail_size;
    case engine::DetailMode::kRelative:
      return brush.detail_size * dab.pixel_size_world;
    case engine::DetailMode::kBrushRelative:
      return brush.detail_size * brush.radius_world;
  }
  return brush.detail_size;
}

double dab_cells(const engine::BrushSettings& brush, float detail_world) {
  const double ratio = static_cast<double>(brush.radius_world) / detail_world;
  return copies(brush) * std::numbers::pi * ratio * ratio;
}

double estimate_dab_ms(const engine::BrushSettings& brush, const engine::Dab& dab) {
  const ToolCost c = tool_cost(brush.tool);
  const float detail = dab_detail_world(brush, dab);
  if (!(detail > 0.0f) || !std::isfinite(detail)) return c.fixed_ms;
  const double cells = dab_cells(brush, detail);
  if (!std::isfinite(cells)) return HUGE_VAL;
  return c.fixed_ms + c.per_kcell_ms * cells / 1000.0;
}

double largest_ratio_within(const engine::BrushSettings& brush, double bound_ms) {
  const ToolCost c = tool_cost(brush.tool);
  if (bound_ms <= c.fixed_ms) return 0.0;
  const double cells = (bound_ms - c.fixed_ms) / c.per_kcell_ms * 1000.0;
  return std::sqrt(cells / (copies(brush) * std::numbers::pi));
}

}  // namespace sculpt::session
