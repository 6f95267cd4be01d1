// A participant's work budget (session/work_budget.h) and the dab cost model
// (session/dab_cost.h): what is admitted, what is refused, how a charge is settled and how
// the correction follows measured costs. Time is passed in, never waited for.

#include "session/work_budget.h"

#include <gtest/gtest.h>

#include "session/dab_cost.h"

namespace sculpt::session {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

WorkLimits limits(double rate, double burst, std::size_t queue) {
  WorkLimits l;
  l.engine_ms_per_second = rate;
  l.burst_ms = burst;
  l.max_queued_events = queue;
  return l;
}

TEST(WorkBudget, RefusesBeyondTheBurstAndRefillsAtTheRate) {
  WorkBudget b(limits(100, 100, 1000));
  const auto t0 = Clock::now();
  EXPECT_EQ(b.admit(60, t0), WorkBudget::Admission::kAdmitted);
  EXPECT_EQ(b.admit(60, t0), WorkBudget::Admission::kOverBudget) << "40 ms left, 60 asked";
  EXPECT_EQ(b.admit(40, t0), WorkBudget::Admission::kAdmitted);
  // 0.5 s refills 50 ms
  EXPECT_EQ(b.admit(60, t0 + milliseconds(500)), WorkBudget::Admission::kOverBudget);
  EXPECT_EQ(b.admit(50, t0 + milliseconds(500)), WorkBudget::Admission::kAdmitted);
  EXPECT_EQ(b.queued(), 3u);
}

TEST(WorkBudget, BoundsTheQueueAndSettlingFreesIt) {
  WorkBudget b(limits(1000, 1000, 2));
  const auto t0 = Clock::now();
  EXPECT_EQ(b.admit(0, t0), WorkBudget::Admission::kAdmitted);
  EXPECT_EQ(b.admit(0, t0), WorkBudget::Admission::kAdmitted);
  EXPECT_EQ(b.admit(0, t0), WorkBudget::Admission::kQueueFull);
  b.settle(0, 0, 0);
  EXPECT_EQ(b.admit(0, t0), WorkBudget::Admission::kAdmitted);
}

TEST(WorkBudget, SettlingChargesTheMeasuredCostAndRefundsDrops) {
  WorkBudget b(limits(100, 100, 10));
  const auto t0 = Clock::now();
  ASSERT_EQ(b.admit(10, t0), WorkBudget::Admission::kAdmitted);
  b.settle(10, 10, 70);  // took 70 ms where 10 were charged
  EXPECT_DOUBLE_EQ(b.tokens_ms(), 30.0);
  ASSERT_EQ(b.admit(20, t0), WorkBudget::Admission::kAdmitted);
  b.settle(20, 20, 0);  // dropped: refunded
  EXPECT_DOUBLE_EQ(b.tokens_ms(), 30.0);
  // a debt is allowed, and refused until it is repaid
  ASSERT_EQ(b.admit(30, t0), WorkBudget::Admission::kAdmitted);
  b.settle(30, 30, 100);
  EXPECT_LT(b.tokens_ms(), 0.0);
  EXPECT_EQ(b.admit(1, t0), WorkBudget::Admission::kOverBudget);
}

TEST(WorkBudget, TheCorrectionFollowsTheMeasuredRatio) {
  WorkBudget b(limits(1e6, 1e6, 1000));
  for (int i = 0; i < 40; ++i) {
    ASSERT_EQ(b.admit(0, Clock::now()), WorkBudget::Admission::kAdmitted);
    b.settle(0, 2.0, 6.0);  // three times the estimate, every time
  }
  EXPECT_NEAR(b.correction(), 3.0, 0.01);
  EXPECT_NEAR(b.corrected(2.0), 6.0, 0.03);
}

TEST(DabCost, GrowsWithTheBrushAreaInDetailCellsAndMirrorCopies) {
  engine::BrushSettings brush;
  brush.tool = engine::BrushTool::kSmooth;
  brush.radius_world = 0.2f;
  brush.detail_size = 0.02f;
  const engine::Dab dab;
  const double small = estimate_dab_ms(brush, dab);
  brush.radius_world = 0.4f;  // 4x the cells
  const double big = estimate_dab_ms(brush, dab);
  EXPECT_GT(big, 3.0 * small);
  brush.mirror[0] = true;  // two copies
  EXPECT_NEAR(estimate_dab_ms(brush, dab), 2.0 * big, 0.5 * big);
  // brush-relative detail: the ratio is the detail's inverse, whatever the radius
  brush.mirror[0] = false;
  brush.detail_mode = engine::DetailMode::kBrushRelative;
  brush.detail_size = 0.05f;
  EXPECT_NEAR(dab_cells(brush, dab_detail_world(brush, dab)), 3.14159265358979 * 400.0, 0.01);
}

TEST(DabCost, TheLargestRatioWithinABoundIsEstimatedAtTheBound) {
  engine::BrushSettings brush;
  brush.tool = engine::BrushTool::kInflate;
  const double ratio = largest_ratio_within(brush, 50.0);
  ASSERT_GT(ratio, 1.0);
  brush.detail_size = 0.01f;
  brush.radius_world = static_cast<float>(ratio * 0.01);
  EXPECT_NEAR(estimate_dab_ms(brush, engine::Dab{}), 50.0, 0.5);
}

}  // namespace
}  // namespace sculpt::session
