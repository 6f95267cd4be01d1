// Session keys: URL-safe text of 144 random bits, different every time; the hash is SHA-256 of
// the text; a key opens exactly its role, and nothing opens a session without keys.

#include "session/keys.h"

#include <gtest/gtest.h>

#include <set>

namespace sculpt::session {
namespace {

TEST(SessionKeys, AreUrlSafeTextOfAtLeast128RandomBits) {
  std::set<std::string> seen;
  for (int i = 0; i < 200; ++i) {
    SessionKeys keys;
    ASSERT_TRUE(new_session_keys(&keys));
    for (const std::string& k : {keys.editor, keys.viewer}) {
      EXPECT_EQ(k.size(), 24u) << k;  // 18 bytes in base64url, no padding
      EXPECT_EQ(k.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                                    "0123456789-_"),
                std::string::npos)
          << k;
      EXPECT_TRUE(seen.insert(k).second) << "a key came twice: " << k;
    }
  }
  static_assert(kKeyRandomBytes * 8 >= 128);
}

TEST(SessionKeys, HashIsSha256OfTheText) {
  // the FIPS 180-2 test vector for "abc"
  const std::string h = hash_key("abc");
  ASSERT_EQ(h.size(), 32u);
  static constexpr unsigned char kAbc[] = {0xba, 0x78, 0x16, 0xbf, 0x8f, 0x01, 0xcf, 0xea,
                                           0x41, 0x41, 0x40, 0xde, 0x5d, 0xae, 0x22, 0x23,
                                           0xb0, 0x03, 0x61, 0xa3, 0x96, 0x17, 0x7a, 0x9c,
                                           0xb4, 0x10, 0xff, 0x61, 0xf2, 0x00, 0x15, 0xad};
  EXPECT_EQ(h, std::string(reinterpret_cast<const char*>(kAbc), sizeof kAbc));
}

TEST(SessionKeys, EachKeyOpensItsOwnRoleOnly) {
  SessionKeys keys;
  ASSERT_TRUE(new_session_keys(&keys));
  const store::KeyHashes hashes = hash_keys(keys);
  EXPECT_EQ(key_role(hashes, keys.editor), KeyRole::kEditor);
  EXPECT_EQ(key_role(hashes, keys.viewer), KeyRole::kViewer);
  EXPECT_EQ(key_role(hashes, ""), KeyRole::kNone);
  EXPECT_EQ(key_role(hashes, keys.editor + "x"), KeyRole::kNone);
  EXPECT_EQ(key_role(hashes, keys.editor.substr(1)), KeyRole::kNone);
  // the hash itself is no key (the store's content opens nothing)
  EXPECT_EQ(key_role(hashes, hashes.editor), KeyRole::kNone);
  // a session stored before keys existed: nothing opens it
  EXPECT_EQ(key_role(store::KeyHashes{}, keys.editor), KeyRole::kNone);
  EXPECT_EQ(key_role(store::KeyHashes{}, ""), KeyRole::kNone);
}

TEST(SessionKeys, ConstantTimeEqualIsEquality) {
  EXPECT_TRUE(constant_time_equal("", ""));
  EXPECT_TRUE(constant_time_equal(std::string("a\0b", 3), std::string("a\0b", 3)));
  EXPECT_FALSE(constant_time_equal(std::string("a\0b", 3), std::string("a\0c", 3)));
  EXPECT_FALSE(constant_time_equal("ab", "abc"));
}

}  // namespace
}  // namespace sculpt::session
