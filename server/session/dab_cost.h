#pragma once
// What a dab will cost in engine time, estimated from what is known before applying it
// (docs/server.md, "Budgets"): the brush's area in detail cells and its tool. A dab's
// pipeline (domain, sculpt, subdivide, decimate, flip, relax) touches every face under the
// brush, and at the target detail there are about (radius / detail)^2 of them per unit of
// brush area, so engine time grows with
//
//   cells = copies x pi x (radius_world / detail_world)^2
//
// (copies: 2 per mirror axis). The model is one line per tool, ms = fixed + per_kcell x
// cells / 1000, fitted on this machine by `sculpt_dab_cost_bench` (bench/dab_cost_bench.cpp;
// the figures are in docs/benchmarks.md). It ignores the mesh density under the brush (not
// known without a query on the strand): the first dabs on a coarse region refine it and cost
// more, later ones less. A participant's own measured costs correct it (WorkBudget, a running
// ratio of measured to estimated).

#include "engine/brush.h"

namespace sculpt::session {

// The brush area of one dab in detail cells (see above); `detail_world` is the dab's
// resolved detail size (> 0).
double dab_cells(const engine::BrushSettings& brush, float detail_world);

// The dab's world detail size, as the engine resolves it (0 when the dab gives none:
// relative detail without a pixel size).
float dab_detail_world(const engine::BrushSettings& brush, const engine::Dab& dab);

// The model's engine time of one dab, milliseconds (> 0). A dab the engine would refuse
// (detail 0) is estimated at the tool's fixed cost.
double estimate_dab_ms(const engine::BrushSettings& brush, const engine::Dab& dab);

// The largest radius / detail ratio whose estimate stays within `bound_ms` for this brush's
// tool and mirror copies (0 when even the smallest brush exceeds it). For refusal messages.
double largest_ratio_within(const engine::BrushSettings& brush, double bound_ms);

}  // namespace sculpt::session
