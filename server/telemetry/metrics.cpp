#include "telemetry/metrics.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <exception>
#include <map>
#include <mutex>
#include <stdexcept>
#include <system_error>

namespace sculpt::telemetry {
namespace {

static_assert(std::atomic<double>::is_always_lock_free, "metrics need lock-free doubles");
static_assert(std::atomic<std::uint64_t>::is_always_lock_free, "metrics need lock-free counts");

enum class Type { kCounter, kGauge, kHistogram };

std::string_view type_name(Type type) {
  switch (type) {
    case Type::kCounter:
      return "counter";
    case Type::kGauge:
      return "gauge";
    case Type::kHistogram:
      return "histogram";
  }
  return "untyped";
}

bool is_letter(char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_'; }
bool is_digit(char c) { return c >= '0' && c <= '9'; }

bool is_valid_metric_name(std::string_view name) {
  if (name.empty() || !(is_letter(name[0]) || name[0] == ':')) return false;
  return std::all_of(name.begin(), name.end(),
                     [](char c) { return is_letter(c) || is_digit(c) || c == ':'; });
}

bool is_valid_label_name(std::string_view name) {
  if (name.empty() || !is_letter(name[0]) || name.starts_with("__")) return false;
  return std::all_of(name.begin(), name.end(), [](char c) { return is_letter(c) || is_digit(c); });
}

// The label set sorted by name, validated.
Labels canonical_labels(std::string_view metric, const Labels& labels, Type type) {
  Labels sorted = labels;
  std::sort(sorted.begin(), sorted.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  for (std::size_t i = 0; i < sorted.size(); ++i) {
    const std::string& label = sorted[i].first;
    if (!is_valid_label_name(label)) {
      throw std::invalid_argument("metric " + std::string(metric) + ": invalid label name '" +
                                  label + "'");
    }
    if (i > 0 && sorted[i - 1].first == label) {
      throw std::invalid_argument("metric " + std::string(metric) + ": label '" + label +
                                  "' given twice");
    }
    if (type == Type::kHistogram && label == "le") {
      throw std::invalid_argument("metric " + std::string(metric) +
                                  ": 'le' is reserved for histogram buckets");
    }
  }
  return sorted;
}

std::string format_value(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  // note: integral values print without exponent or fraction (counts read naturally)
  if (v == std::trunc(v) && std::fabs(v) < 9007199254740992.0) {
    return std::to_string(static_cast<std::int64_t>(v));
  }
  char buf[64];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), v);
  if (ec != std::errc()) return "NaN";
  return std::string(buf, end);
}

void append_escaped(std::string& out, std::string_view s, bool escape_quotes) {
  for (const char c : s) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '\n') {
      out += "\\n";
    } else if (c == '"' && escape_quotes) {
      out += "\\\"";
    } else {
      out += c;
    }
  }
}

// `{a="x",b="y"}`, with `le="..."` last when given; nothing for no labels at all.
void append_labels(std::string& out, const Labels& labels, std::string_view le = {}) {
  if (labels.empty() && le.empty()) return;
  out += '{';
  bool first = true;
  for (const auto& [name, value] : labels) {
    if (!first) out += ',';
    first = false;
    out += name;
    out += "=\"";
    append_escaped(out, value, /*escape_quotes=*/true);
    out += '"';
  }
  if (!le.empty()) {
    if (!first) out += ',';
    out += "le=\"";
    out += le;
    out += '"';
  }
  out += '}';
}

void append_sample(std::string& out, std::string_view name, std::string_view suffix,
                   const Labels& labels, std::string_view value, std::string_view le = {}) {
  out += name;
  out += suffix;
  append_labels(out, labels, le);
  out += ' ';
  out += value;
  out += '\n';
}

std::string counter_text(const Counter& c) {
  const std::uint64_t integral = c.integral_value();
  const double fractional = c.fractional_value();
  if (fractional == 0.0) return std::to_string(integral);
  return format_value(static_cast<double>(integral) + fractional);
}

struct Series {
  std::unique_ptr<Counter> counter;
  std::unique_ptr<Gauge> gauge;
  std::unique_ptr<Histogram> histogram;
  std::function<double()> fn;
};

struct Family {
  Type type = Type::kCounter;
  std::string help;
  std::vector<std::string> label_names;  // sorted
  std::vector<double> bounds;            // histograms only, without +Inf
  std::map<Labels, Series> series;       // key: labels sorted by name
};

std::vector<double> without_trailing_inf(std::vector<double> bounds) {
  if (!bounds.empty() && std::isinf(bounds.back()) && bounds.back() > 0) bounds.pop_back();
  return bounds;
}

}  // namespace

struct Registry::Impl {
  mutable std::mutex mutex;
  std::map<std::string, Family, std::less<>> families;

  // The family `name`, created if absent, after checking it agrees with `type`, the label
  // names of `labels` (canonical) and, for histograms, `bounds`. Call with `mutex` held.
  Family& family(std::string_view name, std::string_view help, Type type, const Labels& labels,
                 const std::vector<double>* bounds) {
    std::vector<std::string> label_names;
    label_names.reserve(labels.size());
    for (const auto& label : labels) label_names.push_back(label.first);
    auto it = families.find(name);
    if (it == families.end()) {
      Family f;
      f.type = type;
      f.help = std::string(help);
      f.label_names = std::move(label_names);
      if (bounds) f.bounds = *bounds;
      return families.emplace(std::string(name), std::move(f)).first->second;
    }
    Family& f = it->second;
    if (f.type != type) {
      throw std::logic_error("metric " + std::string(name) + " is a " +
                             std::string(type_name(f.type)) + ", not a " +
                             std::string(type_name(type)));
    }
    if (f.label_names != label_names) {
      throw std::logic_error("metric " + std::string(name) +
                             ": every series of a family needs the same label names");
    }
    if (bounds && f.bounds != *bounds) {
      throw std::logic_error("metric " + std::string(name) + ": histogram buckets differ");
    }
    return f;
  }
};

double Counter::value() const { return static_cast<double>(integral_value()) + fractional_value(); }

Histogram::Histogram(std::vector<double> bucket_bounds)
    : bounds_(without_trailing_inf(std::move(bucket_bounds))),
      counts_(std::make_unique<std::atomic<std::uint64_t>[]>(bounds_.size() + 1)) {
  for (std::size_t i = 0; i < bounds_.size(); ++i) {
    if (!std::isfinite(bounds_[i])) {
      throw std::invalid_argument("histogram bucket bounds must be finite");
    }
    if (i > 0 && !(bounds_[i - 1] < bounds_[i])) {
      throw std::invalid_argument("histogram bucket bounds must be strictly increasing");
    }
  }
}

void Histogram::observe(double v) {
  if (std::isnan(v)) return;
  // first bound >= v: `le` is inclusive; past the end is the +Inf bucket
  const auto i = static_cast<std::size_t>(std::lower_bound(bounds_.begin(), bounds_.end(), v) -
                                          bounds_.begin());
  counts_[i].fetch_add(1, std::memory_order_relaxed);
  sum_.fetch_add(v, std::memory_order_relaxed);
}

std::uint64_t Histogram::count() const {
  std::uint64_t total = 0;
  for (std::size_t i = 0; i <= bounds_.size(); ++i) total += bucket_count(i);
  return total;
}

std::vector<double> exponential_buckets(double start, double factor, int count) {
  if (!(start > 0) || !(factor > 1) || count < 1) {
    throw std::invalid_argument("exponential_buckets needs start > 0, factor > 1, count >= 1");
  }
  std::vector<double> bounds;
  bounds.reserve(static_cast<std::size_t>(count));
  double b = start;
  for (int i = 0; i < count; ++i, b *= factor) bounds.push_back(b);
  return bounds;
}

std::vector<double> linear_buckets(double start, double width, int count) {
  if (!(width > 0) || count < 1 || !std::isfinite(start)) {
    throw std::invalid_argument("linear_buckets needs width > 0, count >= 1");
  }
  std::vector<double> bounds;
  bounds.reserve(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) bounds.push_back(start + width * i);
  return bounds;
}

Registry::Registry() : impl_(std::make_unique<Impl>()) {}
Registry::~Registry() = default;

Counter& Registry::counter(std::string_view name, std::string_view help, const Labels& labels) {
  if (!is_valid_metric_name(name)) {
    throw std::invalid_argument("invalid metric name '" + std::string(name) + "'");
  }
  Labels key = canonical_labels(name, labels, Type::kCounter);
  std::lock_guard lock(impl_->mutex);
  Family& f = impl_->family(name, help, Type::kCounter, key, nullptr);
  Series& s = f.series[std::move(key)];
  if (!s.counter) s.counter = std::make_unique<Counter>();
  return *s.counter;
}

Gauge& Registry::gauge(std::string_view name, std::string_view help, const Labels& labels) {
  if (!is_valid_metric_name(name)) {
    throw std::invalid_argument("invalid metric name '" + std::string(name) + "'");
  }
  Labels key = canonical_labels(name, labels, Type::kGauge);
  std::lock_guard lock(impl_->mutex);
  Family& f = impl_->family(name, help, Type::kGauge, key, nullptr);
  Series& s = f.series[std::move(key)];
  if (s.fn) {
    throw std::logic_error("metric " + std::string(name) + ": series is a gauge_fn");
  }
  if (!s.gauge) s.gauge = std::make_unique<Gauge>();
  return *s.gauge;
}

Histogram& Registry::histogram(std::string_view name, std::string_view help,
                               const std::vector<double>& bucket_bounds, const Labels& labels) {
  if (!is_valid_metric_name(name)) {
    throw std::invalid_argument("invalid metric name '" + std::string(name) + "'");
  }
  Labels key = canonical_labels(name, labels, Type::kHistogram);
  // validates the bounds before anything is registered
  auto fresh = std::make_unique<Histogram>(bucket_bounds);
  std::lock_guard lock(impl_->mutex);
  Family& f = impl_->family(name, help, Type::kHistogram, key, &fresh->bounds());
  Series& s = f.series[std::move(key)];
  if (!s.histogram) s.histogram = std::move(fresh);
  return *s.histogram;
}

void Registry::gauge_fn(std::string_view name, std::string_view help, std::function<double()> fn,
                        const Labels& labels) {
  if (!is_valid_metric_name(name)) {
    throw std::invalid_argument("invalid metric name '" + std::string(name) + "'");
  }
  if (!fn) throw std::invalid_argument("metric " + std::string(name) + ": empty gauge_fn");
  Labels key = canonical_labels(name, labels, Type::kGauge);
  std::lock_guard lock(impl_->mutex);
  Family& f = impl_->family(name, help, Type::kGauge, key, nullptr);
  Series& s = f.series[std::move(key)];
  if (s.fn || s.gauge) {
    throw std::logic_error("metric " + std::string(name) + ": series registered twice");
  }
  s.fn = std::move(fn);
}

std::string Registry::render() const {
  std::string out;
  std::lock_guard lock(impl_->mutex);
  for (const auto& [name, f] : impl_->families) {
    out += "# HELP ";
    out += name;
    out += ' ';
    append_escaped(out, f.help, /*escape_quotes=*/false);
    out += "\n# TYPE ";
    out += name;
    out += ' ';
    out += type_name(f.type);
    out += '\n';
    for (const auto& [labels, s] : f.series) {
      if (s.counter) {
        append_sample(out, name, "", labels, counter_text(*s.counter));
      } else if (s.gauge) {
        append_sample(out, name, "", labels, format_value(s.gauge->value()));
      } else if (s.fn) {
        double v;
        try {
          v = s.fn();
        } catch (...) {
          v = std::nan("");
        }
        append_sample(out, name, "", labels, format_value(v));
      } else if (s.histogram) {
        const Histogram& h = *s.histogram;
        // read each bucket once; _count is their sum, so +Inf == _count by construction
        std::uint64_t cumulative = 0;
        for (std::size_t i = 0; i < h.bounds().size(); ++i) {
          cumulative += h.bucket_count(i);
          append_sample(out, name, "_bucket", labels, std::to_string(cumulative),
                        format_value(h.bounds()[i]));
        }
        cumulative += h.bucket_count(h.bounds().size());
        append_sample(out, name, "_bucket", labels, std::to_string(cumulative), "+Inf");
        append_sample(out, name, "_sum", labels, format_value(h.sum()));
        append_sample(out, name, "_count", labels, std::to_string(cumulative));
      }
    }
  }
  return out;
}

}  // namespace sculpt::telemetry
