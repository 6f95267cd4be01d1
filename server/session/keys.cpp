#include "session/keys.h"

#include <openssl/crypto.h>
#include <openssl/rand.h>
#include <openssl/sha.h>

#include <array>
#include <chrono>
#include <string>

namespace sculpt::session {
namespace {

// base64url (RFC 4648 section 5) without padding
std::string base64url(const unsigned char* data, std::size_t n) {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  std::string out;
  out.reserve((n * 4 + 2) / 3);
  std::size_t i = 0;
  for (; i + 3 <= n; i += 3) {
    const unsigned v = (data[i] << 16) | (data[i + 1] << 8) | data[i + 2];
    for (int shift = 18; shift >= 0; shift -= 6) out += kAlphabet[(v >> shift) & 63];
  }
  if (i + 1 == n) {
    const unsigned v = data[i] << 16;
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
  } else if (i + 2 == n) {
    const unsigned v = (data[i] << 16) | (data[i + 1] << 8);
    for (int shift = 18; shift >= 6; shift -= 6) out += kAlphabet[(v >> shift) & 63];
  }
  return out;
}

bool random_key(std::string* out) {
  std::array<unsigned char, kKeyRandomBytes> bytes{};
  if (RAND_bytes(bytes.data(), static_cast<int>(bytes.size())) != 1) return false;
  *out = base64url(bytes.data(), bytes.size());
  OPENSSL_cleanse(bytes.data(), bytes.size());
  return true;
}

}  // namespace

std::string new_author_token() {
  std::string token;
  if (!random_key(&token)) {
    // note: the CSPRNG failing is rare enough that a clock-based token (unique, guessable)
    // is the better failure than refusing the join
    token = std::to_string(std::chrono::steady_clock::now().time_since_epoch().count());
    token.append(16, '0');
  }
  return token;
}

engine::Status new_session_keys(SessionKeys* out) {
  SessionKeys keys;
  if (!random_key(&keys.editor) || !random_key(&keys.viewer))
    return engine::internal_error("the random number generator failed; no session created");
  *out = std::move(keys);
  return engine::Status::ok();
}

std::string hash_key(std::string_view key) {
  std::array<unsigned char, SHA256_DIGEST_LENGTH> digest{};
  SHA256(reinterpret_cast<const unsigned char*>(key.data()), key.size(), digest.data());
  return std::string(reinterpret_cast<const char*>(digest.data()), digest.size());
}

store::KeyHashes hash_keys(const SessionKeys& keys) {
  return {hash_key(keys.editor), hash_key(keys.viewer)};
}

bool constant_time_equal(std::string_view a, std::string_view b) {
  return a.size() == b.size() && CRYPTO_memcmp(a.data(), b.data(), a.size()) == 0;
}

KeyRole key_role(const store::KeyHashes& hashes, std::string_view key) {
  if (key.empty() || hashes.empty()) return KeyRole::kNone;
  const std::string hash = hash_key(key);
  // note: both compared whatever the first gives, so the time does not say which key it was
  const bool editor = constant_time_equal(hash, hashes.editor);
  const bool viewer = constant_time_equal(hash, hashes.viewer);
  if (editor) return KeyRole::kEditor;
  return viewer ? KeyRole::kViewer : KeyRole::kNone;
}

}  // namespace sculpt::session
