#include "load/latency.h"

#include <algorithm>
#include <cmath>

namespace sculpt::load {

const std::vector<double>& histogram_bounds_ms() {
  static const std::vector<double> bounds = [] {
    std::vector<double> b;
    for (int k = -10; k <= 50; ++k) b.push_back(std::pow(10.0, k / 10.0));
    return b;
  }();
  return bounds;
}

double quantile_sorted(const std::vector<float>& sorted, double q) {
  if (sorted.empty()) return 0.0;
  // nearest rank: the smallest sample with at least q of all samples at or below it
  const double rank = std::ceil(q * static_cast<double>(sorted.size()));
  const std::size_t i = rank < 1.0 ? 0 : static_cast<std::size_t>(rank) - 1;
  return sorted[std::min(i, sorted.size() - 1)];
}

LatencySummary summarize(std::vector<float>& samples) {
  LatencySummary s;
  const std::vector<double>& bounds = histogram_bounds_ms();
  s.counts.assign(bounds.size() + 1, 0);
  if (samples.empty()) return s;
  std::sort(samples.begin(), samples.end());
  s.count = samples.size();
  double sum = 0.0;
  std::size_t b = 0;
  for (const float v : samples) {
    sum += v;
    while (b < bounds.size() && v > bounds[b]) ++b;
    ++s.counts[b];
  }
  s.min_ms = samples.front();
  s.max_ms = samples.back();
  s.mean_ms = sum / static_cast<double>(samples.size());
  s.p50_ms = quantile_sorted(samples, 0.50);
  s.p90_ms = quantile_sorted(samples, 0.90);
  s.p99_ms = quantile_sorted(samples, 0.99);
  s.p999_ms = quantile_sorted(samples, 0.999);
  return s;
}

}  // namespace sculpt::load
