#pragma once
// The one map from the service's errors to what its transports say (STYLE.md, "Errors in
// three layers", layer 3). The session reports engine::Status values and never numbers
// them; here each engine::ErrorCode gets its gRPC status code, the wire's vocabulary
// (EventError.code, the status that ends a call or stream, the JSON API's "code"), and
// every other transport's rendering derives from that code:
//
//   engine code            gRPC                 HTTP (JSON API)   WebSocket close
//   kOk                    0  OK                200               1000
//   kInvalidArgument       3  INVALID_ARGUMENT  400               1008
//   kFailedPrecondition    9  FAILED_PRECONDITION 400             1008
//   kNotFound              5  NOT_FOUND         404               1008
//   kResourceExhausted     8  RESOURCE_EXHAUSTED 429              1008
//   kUnavailable          14  UNAVAILABLE       503               1013
//   kInternal             13  INTERNAL          500               1011
//   kPermissionDenied      7  PERMISSION_DENIED 403               1008
//   (net/access.h)        16  UNAUTHENTICATED   401               1008
//
// A third transport adds its column here, as a function of the gRPC code.

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <string>

#include "engine/errors.h"

namespace sculpt::net {

// The gRPC status code of an engine/session error code.
grpc::StatusCode grpc_code(engine::ErrorCode code);
// The same as a number, for EventError.code (the Outbox's wire code: session/outbox.h).
std::int32_t wire_code(engine::ErrorCode code);
// engine/session error -> gRPC status (its message kept).
grpc::Status to_grpc(const engine::Status& status);

// NOT_FOUND "no session '<id>'" (every call naming a session), the id quoted as every
// echo of client text is: at most engine::kMaxQuotedBytes of it (engine/errors.h).
grpc::Status unknown_session(const std::string& id);

// Why a session-scoped call found no session (SessionRegistry::lookup): unknown_session()
// for NOT_FOUND, else the lookup's status (UNAVAILABLE while another replica serves it).
grpc::Status lookup_failure(const std::string& id, const engine::Status& status);

// The trailing metadata key of an UNAVAILABLE because another replica serves the session:
// that replica's advertised address (docs/cluster.md, "Routing").
inline constexpr char kOwnerMetadata[] = "x-sculpt-owner";

// "NOT_FOUND" for 5; "UNKNOWN" for a number that is not a gRPC code.
const char* grpc_code_name(int grpc_code);

// The HTTP status of the JSON API's answer for a gRPC status code (the table above; 500 for
// a code outside it).
int http_status(grpc::StatusCode code);

// The WebSocket close code for a stream's closing gRPC status code (net/websocket_join.h):
// 1000 OK, 1013 UNAVAILABLE, 1011 INTERNAL, UNKNOWN, DATA_LOSS, DEADLINE_EXCEEDED, 1008 the
// rest (caller errors).
std::uint16_t ws_close_code(int grpc_code);
// "5 NOT_FOUND: no session 'x'", cut to a close frame's 123 bytes.
std::string ws_close_reason(int grpc_code, const std::string& message);

}  // namespace sculpt::net
