// engine::quote_text: how every error message echoes a caller's text.

#include "engine/errors.h"

#include <gtest/gtest.h>

#include <string>

namespace sculpt::engine {
namespace {

TEST(QuoteText, ShortTextIsQuotedWhole) {
  EXPECT_EQ(quote_text(""), "''");
  EXPECT_EQ(quote_text("icosphere:99"), "'icosphere:99'");
  const std::string exactly(kMaxQuotedBytes, 'a');
  EXPECT_EQ(quote_text(exactly), "'" + exactly + "'");
}

TEST(QuoteText, LongTextIsCutToTheLimitAndSaysItsSize) {
  const std::string text(10 * 1024, 'x');
  EXPECT_EQ(quote_text(text), "'" + std::string(kMaxQuotedBytes, 'x') + "...' (10240 bytes)");
  EXPECT_EQ(quote_text(std::string(kMaxQuotedBytes + 1, 'y')),
            "'" + std::string(kMaxQuotedBytes, 'y') + "...' (101 bytes)");
}

TEST(QuoteText, TheCutNeverSplitsAUtf8Sequence) {
  // 99 ASCII bytes, then a 3-byte character straddling byte 100: it is left out whole
  const std::string text = std::string(99, 'a') + "\xE2\x82\xAC" + std::string(50, 'b');
  EXPECT_EQ(quote_text(text), "'" + std::string(99, 'a') + "...' (152 bytes)");
}

}  // namespace
}  // namespace sculpt::engine
