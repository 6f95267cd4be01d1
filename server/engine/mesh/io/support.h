#pragma once
// Internal to engine/mesh/ (the format files and mesh_bytes; callers use mesh_io.h): what
// the readers and writers of every format share. Numbers are parsed strictly (the whole
// token, correctly rounded) and printed as OpenMesh 9's writers print them.

#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

#include "engine/errors.h"
#include "engine/mesh/trimesh.h"

namespace sculpt::engine::io {

// A polygon with more corners is refused by every reader.
inline constexpr std::size_t kMaxPolygonVertices = 1024;

// `s` with its message prefixed by where it happened ("cube.obj:12: ..."); the code is kept.
Status at(const std::string& where, const Status& s);

// --- numbers ----------------------------------------------------------------------------

// All of `t` as a decimal integer (a leading '+' allowed); false otherwise.
bool parse_int(std::string_view t, std::int64_t& out);

// Decimal to float, correctly rounded. Accepts what from_chars accepts, plus a leading '+';
// nan/inf parse (and are rejected later as non-finite); overflow fails; underflow gives a
// subnormal or zero.
bool parse_float(std::string_view t, float& out);

// All of `t` as a double (a leading '+' allowed); false otherwise.
bool parse_double(std::string_view t, double& out);

// A double that fits a float, or false (the cast would be undefined); nan and inf pass
// through, to be rejected as non-finite later.
bool to_float(double d, float& out);

// Appends `x` as printf's "%.9g" does (which is what OpenMesh's writers get from an ostream
// at precision 9): the shortest form with 9 significant digits, enough for any float.
void append_float(std::string& out, float x);

// Appends `x` in decimal.
void append_uint(std::string& out, std::uint64_t x);

// --- bytes ------------------------------------------------------------------------------

// Appends the bytes of `value`, little-endian.
template <class T>
void append_le(std::string& out, T value) {
  static_assert(std::endian::native == std::endian::little);
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out.append(bytes, sizeof(T));
}

// The little-endian T at `p` (no alignment needed).
template <class T>
T load_le(const char* p) {
  static_assert(std::endian::native == std::endian::little);
  T value;
  std::memcpy(&value, p, sizeof(T));
  return value;
}

// --- meshes -----------------------------------------------------------------------------

// kFailedPrecondition ("mesh has deleted elements; compact it first") when `mesh` has a
// deleted vertex or face: the writers' precondition.
Status check_compacted(const TriMesh& mesh);

// --- text -------------------------------------------------------------------------------

// A cursor over text, by line or by token. Lines end at '\n'; '\r' counts as a blank.
class TextCursor {
 public:
  explicit TextCursor(std::string_view text) : p_(text.data()), end_(text.data() + text.size()) {}

  std::size_t line() const { return line_; }
  bool at_end() const { return p_ == end_; }

  // true when nothing but blanks (and a '#' comment, if `comments`) remains on this line
  bool at_line_end(bool comments) {
    skip_blanks();
    return p_ == end_ || *p_ == '\n' || (comments && *p_ == '#');
  }

  // moves to the start of the next line (or the end)
  void next_line() {
    while (p_ != end_ && *p_ != '\n') ++p_;
    if (p_ != end_) {
      ++p_;
      ++line_;
    }
  }

  // skips lines holding only blanks or comments; returns false at the end of the text
  bool skip_empty_lines(bool comments) {
    while (p_ != end_ && at_line_end(comments)) next_line();
    return !at_line_end(comments);
  }

  // the next token on this line, or empty at its end
  std::string_view token_on_line() {
    skip_blanks();
    const char* start = p_;
    while (p_ != end_ && !is_space(*p_)) ++p_;
    return {start, static_cast<std::size_t>(p_ - start)};
  }

  // the next token, crossing lines; empty at the end of the text
  std::string_view token() {
    while (p_ != end_ && is_space(*p_)) {
      if (*p_ == '\n') ++line_;
      ++p_;
    }
    return token_on_line();
  }

 private:
  static bool is_space(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f';
  }
  void skip_blanks() {
    while (p_ != end_ && *p_ != '\n' && is_space(*p_)) ++p_;
  }

  const char* p_;
  const char* end_;
  std::size_t line_ = 1;
};

}  // namespace sculpt::engine::io
