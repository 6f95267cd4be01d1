#pragma once
// Session keys (docs/server.md, "Access"): the two secrets CreateSession hands out, an editor
// key and a viewer key, and the hashes the store keeps instead of them. A key is
// kKeyRandomBytes from the OS CSPRNG as base64url text without padding (URL-safe: it travels in
// share links); its hash is SHA-256 of that text. What a key opens is decided by comparing
// hashes in constant time, so neither a timing nor the store reveals a key.
//
// The policy (who needs which key for what, the operator, --open) is net/access.h's; this
// header only makes and recognises keys.

#include <cstddef>
#include <string>
#include <string_view>

#include "engine/errors.h"
#include "store/session_store.h"

namespace sculpt::session {

inline constexpr std::size_t kKeyRandomBytes = 18;  // 144 bits: 24 characters of text

// What a key opens of one session.
enum class KeyRole { kNone, kViewer, kEditor };

// The secrets of a new session, shown once (CreateSession's reply) and never stored.
struct SessionKeys {
  std::string editor;
  std::string viewer;
};

// Two fresh keys. INTERNAL when the CSPRNG fails (nothing is made then).
engine::Status new_session_keys(SessionKeys* out);

// A participant's undo identity when its Hello named none (Hello.author): random text as a
// key is made, never stored as a secret (it grants undoing that participant's strokes only).
std::string new_author_token();

// SHA-256 of the key's text (32 bytes).
std::string hash_key(std::string_view key);
store::KeyHashes hash_keys(const SessionKeys& keys);

// The role `key` has in a session whose key hashes are `hashes`: kEditor or kViewer when its
// hash equals that one (constant-time comparison), else kNone; always kNone for an empty key
// or a session without keys.
KeyRole key_role(const store::KeyHashes& hashes, std::string_view key);

// Constant-time equality of two byte strings (the time depends on their lengths only).
bool constant_time_equal(std::string_view a, std::string_view b);

}  // namespace sculpt::session
