#include "engine/errors.h"

namespace sculpt::engine {

const char* error_code_name(ErrorCode code) {
  switch (code) {
    case ErrorCode::kOk:
      return "OK";
    case ErrorCode::kInvalidArgument:
      return "INVALID_ARGUMENT";
    case ErrorCode::kFailedPrecondition:
      return "FAILED_PRECONDITION";
    case ErrorCode::kNotFound:
      return "NOT_FOUND";
    case ErrorCode::kResourceExhausted:
      return "RESOURCE_EXHAUSTED";
    case ErrorCode::kUnavailable:
      return "UNAVAILABLE";
    case ErrorCode::kInternal:
      return "INTERNAL";
    case ErrorCode::kPermissionDenied:
      return "PERMISSION_DENIED";
  }
  return "UNKNOWN";
}

std::string quote_text(std::string_view text) {
  std::size_t shown = text.size();
  if (shown > kMaxQuotedBytes) {
    shown = kMaxQuotedBytes;
    // note: back up over continuation bytes (10xxxxxx) so no UTF-8 sequence is split
    while (shown > 0 && (static_cast<unsigned char>(text[shown]) & 0xC0) == 0x80) --shown;
  }
  std::string out;
  out.reserve(shown + 32);
  out.push_back('\'');
  out.append(text.data(), shown);
  if (shown == text.size()) {
    out.push_back('\'');
  } else {
    out.append("...' (");
    out.append(std::to_string(text.size()));
    out.append(" bytes)");
  }
  return out;
}

}  // namespace sculpt::engine
