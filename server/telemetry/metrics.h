#pragma once
// Prometheus metrics for sculpt-server: counters, gauges and histograms in a Registry that
// renders the text exposition format 0.0.4 (served at GET /metrics).
//
//   Registry registry;
//   Counter& dabs = registry.counter("sculpt_dabs_total", "Dabs applied.", {{"brush", "draw"}});
//   Histogram& dab_ms = registry.histogram("sculpt_dab_duration_ms", "Time per dab.",
//                                          exponential_buckets(0.25, 2, 10));
//   dabs.inc();           // lock-free, any thread
//   dab_ms.observe(1.7);  // lock-free, any thread
//   std::string text = registry.render();
//
// A family is one metric name with one type and help text; its series are told apart by
// their label sets. Registry::counter() / gauge() / histogram() return the series for
// (name, labels), creating it on first use; the same (name, labels) always returns the same
// object, whatever the order the labels were given in. References stay valid for the
// registry's lifetime. Look a series up once, outside the hot path (the lookup takes the
// registry mutex), and keep the reference.
//
// Programming errors throw std::logic_error (std::invalid_argument for bad names or
// buckets, a subclass): a metric name outside [a-zA-Z_:][a-zA-Z0-9_:]*, a label name outside
// [a-zA-Z_][a-zA-Z0-9_]* or starting with "__", a label name given twice, "le" as a
// histogram label, a name registered before with another type, series of one family with
// different label names, or histogram buckets that differ from the family's. The help text
// of a family is the one given first.
//
// Rendering: families sorted by name, series by label values, labels by name, so equal
// registries render equal text. Label values escape '\', '"' and newline; help text escapes
// '\' and newline. Values print as integers when they are integral and below 2^53 (counters
// exactly), otherwise in the shortest round-trip form; +Inf, -Inf and NaN as Prometheus spells
// them. A render that runs while other threads update reads every atomic once: a histogram's
// _count is the sum of its buckets as read, so the +Inf bucket always equals _count.

#include <atomic>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace sculpt::telemetry {

// A label set: (name, value) pairs, any order.
using Labels = std::vector<std::pair<std::string, std::string>>;

// The Content-Type of Registry::render()'s text.
inline constexpr std::string_view kPrometheusContentType =
    "text/plain; version=0.0.4; charset=utf-8";

// A monotonically increasing value. Integer increments are exact (one atomic add); double
// increments go to a separate atomic double, so fractional counters (seconds) work too.
class Counter {
 public:
  Counter() = default;
  Counter(const Counter&) = delete;
  Counter& operator=(const Counter&) = delete;

  void inc() { integral_.fetch_add(1, std::memory_order_relaxed); }
  // A negative or NaN amount is ignored: a counter never decreases.
  template <std::integral T>
  void add(T n) {
    if (n > 0) integral_.fetch_add(static_cast<std::uint64_t>(n), std::memory_order_relaxed);
  }
  void add(double v) {
    if (v > 0) fractional_.fetch_add(v, std::memory_order_relaxed);
  }

  // The integer part counted so far, exact, plus the double increments.
  double value() const;
  std::uint64_t integral_value() const { return integral_.load(std::memory_order_relaxed); }
  double fractional_value() const { return fractional_.load(std::memory_order_relaxed); }

 private:
  std::atomic<std::uint64_t> integral_{0};
  std::atomic<double> fractional_{0.0};
};

// A value that goes up and down.
class Gauge {
 public:
  Gauge() = default;
  Gauge(const Gauge&) = delete;
  Gauge& operator=(const Gauge&) = delete;

  void set(double v) { value_.store(v, std::memory_order_relaxed); }
  void add(double v) { value_.fetch_add(v, std::memory_order_relaxed); }
  void sub(double v) { value_.fetch_sub(v, std::memory_order_relaxed); }
  void inc() { add(1.0); }
  void dec() { sub(1.0); }
  double value() const { return value_.load(std::memory_order_relaxed); }

 private:
  std::atomic<double> value_{0.0};
};

// Counts observations into fixed buckets. `bucket_bounds` are the upper bounds (inclusive,
// Prometheus `le`), finite and strictly increasing; a trailing +Inf is implied (and
// accepted if given). Throws std::invalid_argument otherwise.
class Histogram {
 public:
  explicit Histogram(std::vector<double> bucket_bounds);
  Histogram(const Histogram&) = delete;
  Histogram& operator=(const Histogram&) = delete;

  // Lock-free: two relaxed atomic adds. A NaN observation is dropped (it would poison _sum).
  void observe(double v);

  const std::vector<double>& bounds() const { return bounds_; }
  // Observations in bucket i (not cumulative): bounds()[i-1] < v <= bounds()[i];
  // i == bounds().size() is the +Inf bucket.
  std::uint64_t bucket_count(std::size_t i) const {
    return counts_[i].load(std::memory_order_relaxed);
  }
  std::uint64_t count() const;
  double sum() const { return sum_.load(std::memory_order_relaxed); }

 private:
  std::vector<double> bounds_;
  std::unique_ptr<std::atomic<std::uint64_t>[]> counts_;  // bounds_.size() + 1
  std::atomic<double> sum_{0.0};
};

// `count` bounds start, start*factor, start*factor^2, ...; start > 0, factor > 1, count >= 1.
std::vector<double> exponential_buckets(double start, double factor, int count);
// `count` bounds start, start+width, ...; width > 0, count >= 1.
std::vector<double> linear_buckets(double start, double width, int count);

class Registry {
 public:
  Registry();
  ~Registry();
  Registry(const Registry&) = delete;
  Registry& operator=(const Registry&) = delete;

  Counter& counter(std::string_view name, std::string_view help, const Labels& labels = {});
  Gauge& gauge(std::string_view name, std::string_view help, const Labels& labels = {});
  Histogram& histogram(std::string_view name, std::string_view help,
                       const std::vector<double>& bucket_bounds, const Labels& labels = {});

  // A gauge series whose value `fn` computes at each render() (queue depths, session
  // counts). `fn` runs under the registry mutex on the rendering thread: it must not call
  // into this registry, and what it reads must outlive the registry. A throwing `fn`
  // renders NaN. Registering (name, labels) a second time, as a function or as a plain
  // gauge, throws std::logic_error.
  void gauge_fn(std::string_view name, std::string_view help, std::function<double()> fn,
                const Labels& labels = {});

  // The whole registry in the Prometheus text format 0.0.4 (see the top of this file).
  std::string render() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sculpt::telemetry
