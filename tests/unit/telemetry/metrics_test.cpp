// The Prometheus registry: exact exposition text for small registries (order, escaping,
// special values), series identity, programming errors, bucket arithmetic on known
// observations, and exact sums under concurrent updates.

#include "telemetry/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace sculpt::telemetry {
namespace {

TEST(Metrics, RendersSmallRegistryExactly) {
  Registry r;
  // registered out of name order: the output is sorted by family, then by label values
  r.gauge("sculpt_sessions", "Open sessions.").set(2);
  Counter& join = r.counter("sculpt_requests_total", "Requests served.", {{"method", "Join"}});
  join.inc();
  join.add(2);
  r.counter("sculpt_requests_total", "Requests served.", {{"method", "Apply"}}).inc();
  Histogram& h = r.histogram("sculpt_dab_ms", "Time per dab.", {1, 2.5, 10});
  for (double v : {0.5, 1.0, 2.0, 3.0, 20.0}) h.observe(v);

  EXPECT_EQ(r.render(),
            "# HELP sculpt_dab_ms Time per dab.\n"
            "# TYPE sculpt_dab_ms histogram\n"
            "sculpt_dab_ms_bucket{le=\"1\"} 2\n"
            "sculpt_dab_ms_bucket{le=\"2.5\"} 3\n"
            "sculpt_dab_ms_bucket{le=\"10\"} 4\n"
            "sculpt_dab_ms_bucket{le=\"+Inf\"} 5\n"
            "sculpt_dab_ms_sum 26.5\n"
            "sculpt_dab_ms_count 5\n"
            "# HELP sculpt_requests_total Requests served.\n"
            "# TYPE sculpt_requests_total counter\n"
            "sculpt_requests_total{method=\"Apply\"} 1\n"
            "sculpt_requests_total{method=\"Join\"} 3\n"
            "# HELP sculpt_sessions Open sessions.\n"
            "# TYPE sculpt_sessions gauge\n"
            "sculpt_sessions 2\n");
}

TEST(Metrics, EmptyRegistryRendersNothing) { EXPECT_EQ(Registry().render(), ""); }

TEST(Metrics, EscapesLabelValuesAndHelp) {
  Registry r;
  r.counter("c_total", "Help with \\ backslash\nand \"quotes\".", {{"path", "C:\\dir \"x\"\nnext"}})
      .inc();
  EXPECT_EQ(r.render(),
            "# HELP c_total Help with \\\\ backslash\\nand \"quotes\".\n"
            "# TYPE c_total counter\n"
            "c_total{path=\"C:\\\\dir \\\"x\\\"\\nnext\"} 1\n");
}

TEST(Metrics, SortsLabelsByNameAndSeriesByValues) {
  Registry r;
  r.gauge("g", "G.", {{"zone", "b"}, {"app", "x"}}).set(1);
  r.gauge("g", "G.", {{"app", "x"}, {"zone", "a"}}).set(-0.5);
  EXPECT_EQ(r.render(),
            "# HELP g G.\n"
            "# TYPE g gauge\n"
            "g{app=\"x\",zone=\"a\"} -0.5\n"
            "g{app=\"x\",zone=\"b\"} 1\n");
}

TEST(Metrics, SameNameAndLabelsReturnsTheSameMetricInAnyLabelOrder) {
  Registry r;
  Counter& a = r.counter("x_total", "X.", {{"a", "1"}, {"b", "2"}});
  Counter& b = r.counter("x_total", "X.", {{"b", "2"}, {"a", "1"}});
  Counter& other = r.counter("x_total", "X.", {{"a", "1"}, {"b", "3"}});
  EXPECT_EQ(&a, &b);
  EXPECT_NE(&a, &other);
  Histogram& h1 = r.histogram("h", "H.", {1, 2});
  Histogram& h2 = r.histogram("h", "H.", {1, 2, std::numeric_limits<double>::infinity()});
  EXPECT_EQ(&h1, &h2);  // a trailing +Inf bound is the implied one
  EXPECT_EQ(&r.gauge("g", "G."), &r.gauge("g", "G."));
}

TEST(Metrics, TypeMismatchAndInconsistentFamiliesAreLogicErrors) {
  Registry r;
  r.counter("m", "M.");
  EXPECT_THROW(r.gauge("m", "M."), std::logic_error);
  EXPECT_THROW(r.histogram("m", "M.", {1}), std::logic_error);
  EXPECT_THROW(r.gauge_fn("m", "M.", [] { return 1.0; }), std::logic_error);
  // one family, one set of label names
  r.counter("l_total", "L.", {{"method", "a"}});
  EXPECT_THROW(r.counter("l_total", "L.", {{"code", "a"}}), std::logic_error);
  EXPECT_THROW(r.counter("l_total", "L."), std::logic_error);
  // one family, one set of buckets
  r.histogram("h", "H.", {1, 2}, {{"k", "a"}});
  EXPECT_THROW(r.histogram("h", "H.", {1, 3}, {{"k", "b"}}), std::logic_error);
  // nothing was half-registered by the failures
  EXPECT_EQ(r.render(),
            "# HELP h H.\n# TYPE h histogram\n"
            "h_bucket{k=\"a\",le=\"1\"} 0\nh_bucket{k=\"a\",le=\"2\"} 0\n"
            "h_bucket{k=\"a\",le=\"+Inf\"} 0\nh_sum{k=\"a\"} 0\nh_count{k=\"a\"} 0\n"
            "# HELP l_total L.\n# TYPE l_total counter\nl_total{method=\"a\"} 0\n"
            "# HELP m M.\n# TYPE m counter\nm 0\n");
}

TEST(Metrics, RejectsInvalidNames) {
  Registry r;
  for (const char* bad : {"", "1abc", "a-b", "a b", "a.b", "é"}) {
    EXPECT_THROW(r.counter(bad, "."), std::invalid_argument) << bad;
  }
  EXPECT_NO_THROW(r.counter("ok:name_1", "."));
  EXPECT_NO_THROW(r.counter("_x", "."));
  EXPECT_NO_THROW(r.counter(":x", "."));
  for (const char* bad : {"", "1a", "a:b", "a-b", "__reserved"}) {
    EXPECT_THROW(r.gauge("g", ".", {{bad, "v"}}), std::invalid_argument) << bad;
  }
  EXPECT_THROW(r.gauge("g", ".", {{"a", "1"}, {"a", "2"}}), std::invalid_argument);
  EXPECT_THROW(r.histogram("h", ".", {1}, {{"le", "1"}}), std::invalid_argument);
  EXPECT_NO_THROW(r.gauge("g2", ".", {{"le", "1"}}));  // only histograms reserve `le`
}

TEST(Metrics, HistogramBucketsAreInclusiveAndCumulative) {
  Histogram h({0.1, 1, 10});
  // on each bound (inclusive), between bounds, below the first, above the last, NaN dropped
  for (double v : {0.1, 1.0, 10.0, 0.05, 0.5, 5.0, 11.0, -3.0, std::nan("")}) h.observe(v);
  EXPECT_EQ(h.bucket_count(0), 3u);  // 0.1, 0.05, -3
  EXPECT_EQ(h.bucket_count(1), 2u);  // 1, 0.5
  EXPECT_EQ(h.bucket_count(2), 2u);  // 10, 5
  EXPECT_EQ(h.bucket_count(3), 1u);  // 11 (+Inf)
  EXPECT_EQ(h.count(), 8u);
  EXPECT_DOUBLE_EQ(h.sum(), 0.1 + 1 + 10 + 0.05 + 0.5 + 5 + 11 - 3);

  Registry r;
  Histogram& rh = r.histogram("lat_seconds", "Latency.", {0.1, 1, 10}, {{"op", "dab"}});
  for (double v : {0.1, 1.0, 10.0, 0.05, 0.5, 5.0, 11.0, -3.0}) rh.observe(v);
  const std::string text = r.render();
  EXPECT_NE(text.find("lat_seconds_bucket{op=\"dab\",le=\"0.1\"} 3\n"
                      "lat_seconds_bucket{op=\"dab\",le=\"1\"} 5\n"
                      "lat_seconds_bucket{op=\"dab\",le=\"10\"} 7\n"
                      "lat_seconds_bucket{op=\"dab\",le=\"+Inf\"} 8\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("lat_seconds_count{op=\"dab\"} 8\n"), std::string::npos) << text;
}

TEST(Metrics, HistogramRejectsBadBuckets) {
  EXPECT_THROW(Histogram({1, 1}), std::invalid_argument);
  EXPECT_THROW(Histogram({2, 1}), std::invalid_argument);
  EXPECT_THROW(Histogram({1, std::nan("")}), std::invalid_argument);
  EXPECT_THROW(Histogram({-std::numeric_limits<double>::infinity(), 1}), std::invalid_argument);
  Registry r;
  EXPECT_THROW(r.histogram("h", ".", {3, 2}), std::invalid_argument);
  EXPECT_EQ(r.render(), "");  // nothing registered
  // no bounds at all: only the +Inf bucket
  Histogram only_inf({});
  only_inf.observe(4);
  EXPECT_EQ(only_inf.bucket_count(0), 1u);
}

TEST(Metrics, BucketHelpers) {
  EXPECT_EQ(exponential_buckets(1, 2, 4), (std::vector<double>{1, 2, 4, 8}));
  EXPECT_EQ(linear_buckets(0.5, 0.5, 3), (std::vector<double>{0.5, 1.0, 1.5}));
  EXPECT_THROW(exponential_buckets(0, 2, 3), std::invalid_argument);
  EXPECT_THROW(exponential_buckets(1, 1, 3), std::invalid_argument);
  EXPECT_THROW(linear_buckets(0, 1, 0), std::invalid_argument);
}

TEST(Metrics, CounterKeepsIntegersExactAndIgnoresDecreases) {
  Registry r;
  Counter& c = r.counter("bytes_total", "Bytes.");
  c.add(std::uint64_t{9007199254740993});  // 2^53 + 1: not representable as a double
  c.add(-5);                               // ignored
  c.add(-1.5);                             // ignored
  c.add(std::nan(""));                     // ignored
  EXPECT_EQ(c.integral_value(), 9007199254740993u);
  EXPECT_NE(r.render().find("bytes_total 9007199254740993\n"), std::string::npos);

  Counter& s = r.counter("busy_seconds_total", "Seconds.");
  s.add(0.25);
  s.inc();
  EXPECT_DOUBLE_EQ(s.value(), 1.25);
  EXPECT_NE(r.render().find("busy_seconds_total 1.25\n"), std::string::npos);
}

TEST(Metrics, GaugeArithmeticAndSpecialValues) {
  Registry r;
  Gauge& g = r.gauge("g", "G.", {{"k", "a"}});
  g.set(10);
  g.add(2.5);
  g.sub(0.5);
  g.inc();
  g.dec();
  g.dec();
  EXPECT_DOUBLE_EQ(g.value(), 11);
  r.gauge("g", "G.", {{"k", "b"}}).set(std::numeric_limits<double>::infinity());
  r.gauge("g", "G.", {{"k", "c"}}).set(-std::numeric_limits<double>::infinity());
  r.gauge("g", "G.", {{"k", "d"}}).set(std::nan(""));
  r.gauge("g", "G.", {{"k", "e"}}).set(1e300);
  EXPECT_EQ(r.render(),
            "# HELP g G.\n# TYPE g gauge\n"
            "g{k=\"a\"} 11\ng{k=\"b\"} +Inf\ng{k=\"c\"} -Inf\ng{k=\"d\"} NaN\ng{k=\"e\"} 1e+300\n");
}

TEST(Metrics, GaugeFnIsEvaluatedAtEachRender) {
  Registry r;
  int calls = 0;
  r.gauge_fn("queue_depth", "Queued.", [&calls] { return static_cast<double>(++calls); },
             {{"q", "a"}});
  r.gauge_fn("queue_depth", "Queued.", []() -> double { throw std::runtime_error("gone"); },
             {{"q", "b"}});
  EXPECT_EQ(r.render(),
            "# HELP queue_depth Queued.\n# TYPE queue_depth gauge\n"
            "queue_depth{q=\"a\"} 1\nqueue_depth{q=\"b\"} NaN\n");
  EXPECT_NE(r.render().find("queue_depth{q=\"a\"} 2\n"), std::string::npos);
  EXPECT_THROW(r.gauge_fn("queue_depth", ".", [] { return 0.0; }, {{"q", "a"}}), std::logic_error);
  EXPECT_THROW(r.gauge("queue_depth", ".", {{"q", "a"}}), std::logic_error);
}

TEST(Metrics, ConcurrentUpdatesFromFourThreadsSumExactly) {
  Registry r;
  Counter& c = r.counter("n_total", "N.");
  Gauge& g = r.gauge("level", "L.");
  Histogram& h = r.histogram("v", "V.", {1, 2, 3});
  constexpr int kThreads = 4;
  constexpr int kPerThread = 100000;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      // each thread also looks its series up, racing the registry's lookup path
      Counter& mine = r.counter("per_thread_total", "P.", {{"t", std::to_string(t % 2)}});
      for (int i = 0; i < kPerThread; ++i) {
        c.inc();
        mine.inc();
        g.add(1);
        h.observe(static_cast<double>(i % 4));  // 0,1 -> le 1; 2 -> le 2; 3 -> le 3
      }
      // rendering while the others update must be safe too
      (void)r.render();
    });
  }
  for (auto& th : threads) th.join();
  const std::uint64_t total = std::uint64_t{kThreads} * kPerThread;
  EXPECT_EQ(c.integral_value(), total);
  EXPECT_DOUBLE_EQ(g.value(), static_cast<double>(total));
  EXPECT_EQ(h.count(), total);
  EXPECT_EQ(h.bucket_count(0), total / 2);
  EXPECT_EQ(h.bucket_count(1), total / 4);
  EXPECT_EQ(h.bucket_count(2), total / 4);
  EXPECT_DOUBLE_EQ(h.sum(), static_cast<double>(total / 4 * (0 + 1 + 2 + 3)));
  const std::string text = r.render();
  EXPECT_NE(text.find("per_thread_total{t=\"0\"} 200000\nper_thread_total{t=\"1\"} 200000\n"),
            std::string::npos)
      << text;
}

}  // namespace
}  // namespace sculpt::telemetry
