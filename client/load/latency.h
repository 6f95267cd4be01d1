#pragma once
// Latency samples and their summary: exact quantiles from the stored samples (a run of the
// sizes here holds at most a few million floats) and a fixed log-spaced histogram for the
// JSON report, so two reports can be compared bucket by bucket.

#include <cstdint>
#include <vector>

namespace sculpt::load {

// Upper bounds (ms) of the histogram buckets: 0.1 ms to ~100 s, 10 per decade (1, 1.26, 1.58,
// 2, 2.5, 3.2, 4, 5, 6.3, 7.9 x 10^k); a last bucket catches everything above.
const std::vector<double>& histogram_bounds_ms();

struct LatencySummary {
  std::uint64_t count = 0;
  double min_ms = 0, mean_ms = 0, p50_ms = 0, p90_ms = 0, p99_ms = 0, p999_ms = 0, max_ms = 0;
  // counts[i]: samples <= bounds[i] and above bounds[i-1]; counts.back(): above every bound.
  std::vector<std::uint64_t> counts;
};

// Nearest-rank quantile (q in [0, 1]) of sorted samples; 0 when empty.
double quantile_sorted(const std::vector<float>& sorted, double q);

// Sorts `samples` in place and summarizes them (all zero when empty).
LatencySummary summarize(std::vector<float>& samples);

}  // namespace sculpt::load
