#include "net/status.h"

#include <iterator>

#include "net/websocket.h"

namespace sculpt::net {

grpc::StatusCode grpc_code(engine::ErrorCode code) {
  switch (code) {
    case engine::ErrorCode::kOk:
      return grpc::StatusCode::OK;
    case engine::ErrorCode::kInvalidArgument:
      return grpc::StatusCode::INVALID_ARGUMENT;
    case engine::ErrorCode::kNotFound:
      return grpc::StatusCode::NOT_FOUND;
    case engine::ErrorCode::kResourceExhausted:
      return grpc::StatusCode::RESOURCE_EXHAUSTED;
    case engine::ErrorCode::kFailedPrecondition:
      return grpc::StatusCode::FAILED_PRECONDITION;
    case engine::ErrorCode::kInternal:
      return grpc::StatusCode::INTERNAL;
    case engine::ErrorCode::kUnavailable:
      return grpc::StatusCode::UNAVAILABLE;
    case engine::ErrorCode::kPermissionDenied:
      return grpc::StatusCode::PERMISSION_DENIED;
  }
  return grpc::StatusCode::UNKNOWN;
}

std::int32_t wire_code(engine::ErrorCode code) {
  return static_cast<std::int32_t>(grpc_code(code));
}

grpc::Status to_grpc(const engine::Status& status) {
  if (status) return grpc::Status::OK;
  return grpc::Status(grpc_code(status.code()), status.message());
}

grpc::Status unknown_session(const std::string& id) {
  return grpc::Status(grpc::StatusCode::NOT_FOUND, "no session " + engine::quote_text(id));
}

grpc::Status lookup_failure(const std::string& id, const engine::Status& status) {
  if (status.code() == engine::ErrorCode::kNotFound) return unknown_session(id);
  return to_grpc(status);
}

const char* grpc_code_name(int grpc_code) {
  static constexpr const char* kNames[] = {"OK",
                                           "CANCELLED",
                                           "UNKNOWN",
                                           "INVALID_ARGUMENT",
                                           "DEADLINE_EXCEEDED",
                                           "NOT_FOUND",
                                           "ALREADY_EXISTS",
                                           "PERMISSION_DENIED",
                                           "RESOURCE_EXHAUSTED",
                                           "FAILED_PRECONDITION",
                                           "ABORTED",
                                           "OUT_OF_RANGE",
                                           "UNIMPLEMENTED",
                                           "INTERNAL",
                                           "UNAVAILABLE",
                                           "DATA_LOSS",
                                           "UNAUTHENTICATED"};
  if (grpc_code < 0 || grpc_code >= static_cast<int>(std::size(kNames))) return "UNKNOWN";
  return kNames[grpc_code];
}

int http_status(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return 200;
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::FAILED_PRECONDITION:
      return 400;
    case grpc::StatusCode::UNAUTHENTICATED:
      return 401;
    case grpc::StatusCode::PERMISSION_DENIED:
      return 403;
    case grpc::StatusCode::NOT_FOUND:
      return 404;
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return 429;
    case grpc::StatusCode::UNAVAILABLE:
      return 503;
    default:
      return 500;
  }
}

std::uint16_t ws_close_code(int grpc_code) {
  switch (static_cast<grpc::StatusCode>(grpc_code)) {
    case grpc::StatusCode::OK:
      return kCloseNormal;
    case grpc::StatusCode::UNAVAILABLE:
      return kCloseTryAgain;
    case grpc::StatusCode::UNKNOWN:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
    case grpc::StatusCode::INTERNAL:
    case grpc::StatusCode::DATA_LOSS:
      return kCloseInternal;
    default:
      return kClosePolicy;
  }
}

std::string ws_close_reason(int grpc_code, const std::string& message) {
  return truncate_utf8(std::to_string(grpc_code) + " " + grpc_code_name(grpc_code) + ": " +
                       message);
}

}  // namespace sculpt::net
