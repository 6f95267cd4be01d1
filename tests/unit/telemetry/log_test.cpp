// logfmt lines: exact text for a fixed clock (quoting, escaping, numbers), level filtering,
// and whole lines from concurrent threads, through the sink hook and through real stderr.

#include "telemetry/log.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <limits>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace sculpt::telemetry {
namespace {

using namespace std::chrono_literals;

// 2026-12-13T21:30:00.123Z
const std::chrono::system_clock::time_point kTs =
    std::chrono::system_clock::time_point(std::chrono::seconds(1797197400)) + 123ms;

// Captures log() output for one test and restores stderr and the level afterwards.
class CapturedLog {
 public:
  CapturedLog() {
    set_log_sink([this](std::string_view line) { lines_.emplace_back(line); });
  }
  ~CapturedLog() {
    set_log_sink(nullptr);
    set_min_level(Level::kInfo);
  }
  // safe once the logging threads are joined (the sink runs under the log mutex)
  const std::vector<std::string>& lines() const { return lines_; }

 private:
  std::vector<std::string> lines_;
};

TEST(TelemetryLog, FormatsTimestampLevelMessageAndFieldsInOrder) {
  EXPECT_EQ(format_line(kTs, Level::kInfo, "listening",
                        {{"grpc", "127.0.0.1:50051"}, {"http", std::string("127.0.0.1:8080")}}),
            "ts=2026-12-13T21:30:00.123Z level=info msg=listening grpc=127.0.0.1:50051 "
            "http=127.0.0.1:8080\n");
  EXPECT_EQ(format_line(kTs, Level::kError, "x"),
            "ts=2026-12-13T21:30:00.123Z level=error msg=x\n");
}

TEST(TelemetryLog, PadsMillisecondsAndUsesUtc) {
  // epoch + 7 ms: leading zeros kept
  const auto ts = std::chrono::system_clock::time_point(7ms);
  EXPECT_EQ(format_line(ts, Level::kDebug, "m"), "ts=1970-01-01T00:00:00.007Z level=debug msg=m\n");
}

TEST(TelemetryLog, QuotesAndEscapesValuesThatNeedIt) {
  const std::string line = format_line(kTs, Level::kWarn, "session closed",
                                       {{"plain", "a-b_c/d:1"},
                                        {"space", "a b"},
                                        {"eq", "k=v"},
                                        {"quote", "say \"hi\""},
                                        {"newline", "one\ntwo"},
                                        {"ctrl", std::string_view("a\x01z\tq\r", 6)},
                                        {"empty", ""},
                                        {"backslash", "c:\\dir"},
                                        {"backslash_quoted", "c:\\my dir"},
                                        {"utf8", "caf\xc3\xa9"}});
  EXPECT_EQ(line,
            "ts=2026-12-13T21:30:00.123Z level=warn msg=\"session closed\" plain=a-b_c/d:1 "
            "space=\"a b\" eq=\"k=v\" quote=\"say \\\"hi\\\"\" newline=\"one\\ntwo\" "
            "ctrl=\"a\\u0001z\\tq\\r\" empty=\"\" backslash=c:\\dir "
            "backslash_quoted=\"c:\\\\my dir\" utf8=caf\xc3\xa9\n");
}

TEST(TelemetryLog, FormatsNumbersExactlyAndBoolsAsWords) {
  const std::string line = format_line(kTs, Level::kInfo, "n",
                                       {{"i", -3},
                                        {"u", 7u},
                                        {"i64", std::numeric_limits<std::int64_t>::min()},
                                        {"u64", std::numeric_limits<std::uint64_t>::max()},
                                        {"size", std::size_t{42}},
                                        {"ll", 5LL},
                                        {"ms", 1.25},
                                        {"third", 1.0 / 3.0},
                                        {"ok", true},
                                        {"bad", false}});
  EXPECT_EQ(line,
            "ts=2026-12-13T21:30:00.123Z level=info msg=n i=-3 u=7 i64=-9223372036854775808 "
            "u64=18446744073709551615 size=42 ll=5 ms=1.25 third=0.3333333333333333 ok=true "
            "bad=false\n");
}

TEST(TelemetryLog, ParseLevelAcceptsNamesCaseInsensitively) {
  EXPECT_EQ(parse_level("debug"), Level::kDebug);
  EXPECT_EQ(parse_level("INFO"), Level::kInfo);
  EXPECT_EQ(parse_level("Warn"), Level::kWarn);
  EXPECT_EQ(parse_level("warning"), Level::kWarn);
  EXPECT_EQ(parse_level("error"), Level::kError);
  EXPECT_EQ(parse_level(""), std::nullopt);
  EXPECT_EQ(parse_level("verbose"), std::nullopt);
  for (Level l : {Level::kDebug, Level::kInfo, Level::kWarn, Level::kError}) {
    EXPECT_EQ(parse_level(level_name(l)), l);
  }
}

TEST(TelemetryLog, MinLevelDropsLinesBelowIt) {
  CapturedLog captured;
  set_min_level(Level::kWarn);
  EXPECT_FALSE(is_enabled(Level::kInfo));
  EXPECT_TRUE(is_enabled(Level::kError));
  log(Level::kDebug, "d");
  log(Level::kInfo, "i");
  log(Level::kWarn, "w", {{"k", 1}});
  log(Level::kError, "e");
  ASSERT_EQ(captured.lines().size(), 2u);
  EXPECT_NE(captured.lines()[0].find(" level=warn msg=w k=1\n"), std::string::npos);
  EXPECT_NE(captured.lines()[1].find(" level=error msg=e\n"), std::string::npos);
  set_min_level(Level::kDebug);
  log(Level::kDebug, "d");
  EXPECT_EQ(captured.lines().size(), 3u);
}

TEST(TelemetryLog, ConcurrentLinesArriveWholeAndOnePerCall) {
  CapturedLog captured;
  constexpr int kThreads = 4;
  constexpr int kPerThread = 500;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([t] {
      for (int i = 0; i < kPerThread; ++i) {
        log(Level::kInfo, "tick", {{"thread", t}, {"i", i}, {"pad", std::string(100, 'x')}});
      }
    });
  }
  for (auto& th : threads) th.join();
  ASSERT_EQ(captured.lines().size(), static_cast<std::size_t>(kThreads * kPerThread));
  std::vector<int> next(kThreads, 0);
  for (const std::string& line : captured.lines()) {
    ASSERT_EQ(line.back(), '\n');
    ASSERT_EQ(line.find('\n'), line.size() - 1) << line;
    const auto t_pos = line.find(" thread=");
    ASSERT_NE(t_pos, std::string::npos) << line;
    const int t = line[t_pos + 8] - '0';
    ASSERT_GE(t, 0);
    ASSERT_LT(t, kThreads);
    // each thread's lines stay in its own order
    EXPECT_NE(line.find(" i=" + std::to_string(next[t]) + " "), std::string::npos) << line;
    ++next[t];
  }
}

TEST(TelemetryLog, DefaultSinkWritesOneLineToStderr) {
  set_log_sink(nullptr);
  testing::internal::CaptureStderr();
  log(Level::kInfo, "to stderr", {{"k", "v"}});
  const std::string out = testing::internal::GetCapturedStderr();
  ASSERT_FALSE(out.empty());
  EXPECT_TRUE(out.starts_with("ts=")) << out;
  EXPECT_TRUE(out.ends_with(" level=info msg=\"to stderr\" k=v\n")) << out;
}

}  // namespace
}  // namespace sculpt::telemetry
