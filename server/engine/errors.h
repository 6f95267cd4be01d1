#pragma once
// Typed errors at the engine boundary (STYLE.md, "Errors in three layers", layer 2).
// A caller mistake is validated once, up front, and reported here; a rejected call changes
// nothing. net/ maps the codes to gRPC statuses.

#include <cstddef>
#include <string>
#include <string_view>
#include <utility>

namespace sculpt::engine {

enum class ErrorCode {
  kOk = 0,
  kInvalidArgument,     // NaN/infinite numbers, radius out of range, unknown enum values
  kFailedPrecondition,  // a dab outside a begun stroke, undo during a stroke
  kNotFound,            // unknown file
  kResourceExhausted,   // a mesh beyond the face limit
  // not raised by the engine; the session layer (which reuses this type) needs them
  kUnavailable,       // the server is shutting down; an event that could not be persisted
  kInternal,          // the store failed
  kPermissionDenied,  // an event from a read-only participant (joined with the viewer key)
};

class Status {
 public:
  Status() = default;
  Status(ErrorCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status ok() { return {}; }

  bool is_ok() const { return code_ == ErrorCode::kOk; }
  explicit operator bool() const { return is_ok(); }
  ErrorCode code() const { return code_; }
  const std::string& message() const { return message_; }

 private:
  ErrorCode code_ = ErrorCode::kOk;
  std::string message_;
};

inline Status invalid_argument(std::string m) {
  return {ErrorCode::kInvalidArgument, std::move(m)};
}
inline Status failed_precondition(std::string m) {
  return {ErrorCode::kFailedPrecondition, std::move(m)};
}
inline Status not_found(std::string m) { return {ErrorCode::kNotFound, std::move(m)}; }
inline Status resource_exhausted(std::string m) {
  return {ErrorCode::kResourceExhausted, std::move(m)};
}

inline Status unavailable(std::string m) { return {ErrorCode::kUnavailable, std::move(m)}; }
inline Status internal_error(std::string m) { return {ErrorCode::kInternal, std::move(m)}; }
inline Status permission_denied(std::string m) {
  return {ErrorCode::kPermissionDenied, std::move(m)};
}

const char* error_code_name(ErrorCode code);

// The most of a caller's text an error message quotes: a message never echoes a whole
// 10 KB spec, name or id back (into the reply, the log and the JSON API).
inline constexpr std::size_t kMaxQuotedBytes = 100;

// `text` in single quotes for an error message: whole when it has at most kMaxQuotedBytes
// bytes, else its first kMaxQuotedBytes (cut at a UTF-8 boundary) followed by "..." and the
// full size: 'icosphere:xxxx...' (10240 bytes).
std::string quote_text(std::string_view text);

}  // namespace sculpt::engine
