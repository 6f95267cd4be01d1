#pragma once
// The browser's Join: `GET /ws` upgraded to a WebSocket (docs/web.md) carries exactly the
// messages of the gRPC Join stream (net/grpc_service.h), driven by the same
// ParticipantDriver (net/participant_driver.h), so a browser participant and a native one
// are equal.
//
// Frames: client -> server one binary message per serialized sculpt.v1.ClientMessage, the
// first a Hello (exactly like Join; a browser cannot set headers, so the session key comes in
// Hello.key and authorizes the join as gRPC's x-sculpt-key does: net/access.h); server -> client
// one binary message per serialized sculpt.v1.ServerMessage: Joined, Snapshot (or the Delta since
// Hello.resume_after_seq), Presence, then Deltas, Acks, EventErrors and Presence as the session
// produces them. One write is in flight at a time; when it completes the connection takes whatever
// the participant's Outbox holds by then, so a slow browser gets coalesced updates and never holds
// up the session.
//
// Routing: `GET /ws?session=ID` names the session for a proxy (net/routing.h); a Hello
// naming another one is refused (1008, 3 INVALID_ARGUMENT). Without the parameter any
// session may be joined. Liveness: the WebSocket's own pings (WebSocketOptions::idle_timeout).
//
// The end is a close frame whose reason is "<gRPC code number> <CODE_NAME>: <message>"
// (cut to 123 bytes), with the code ws_close_code() gives (net/status.h):
//   1000  the outbox finished with OK (the participant left)
//   1008  INVALID_ARGUMENT and the other caller errors: a first message that is not a
//         Hello, no message within kHelloTimeout of the upgrade, a bad display name, a
//         malformed ClientMessage, an unknown session (5 NOT_FOUND), a missing or wrong
//         key (16 UNAUTHENTICATED, 7 PERMISSION_DENIED), a deleted session (5 NOT_FOUND)
//   1003  a text message (only binary messages carry protobuf)
//   1009  a message above WebSocketOptions::max_message_bytes (reason "message too big:
//         above N bytes", from net/websocket.h)
//   1011  INTERNAL, UNKNOWN, DATA_LOSS, DEADLINE_EXCEEDED (e.g. the session's storage failed)
//   1013  UNAVAILABLE: the server is shutting down (try again later)
// A refused event is not an end: it arrives as an EventError message, as on gRPC.

#include <chrono>
#include <cstdint>
#include <string>

#include "net/access.h"
#include "net/participant_driver.h"  // kHelloTimeout
#include "net/status.h"
#include "net/websocket.h"
#include "session/registry.h"
#include "telemetry/metrics.h"

namespace sculpt::net {

// The endpoint: one Join per accepted WebSocket. `metrics` may be null; with it the
// connections count in sculpt_streams_total, sculpt_bytes_out_total and
// sculpt_messages_out_total like gRPC streams. `registry` and `access` must outlive the
// HttpServer.
WebSocketHandler join_endpoint(session::SessionRegistry& registry, const Access& access,
                               telemetry::Registry* metrics);

}  // namespace sculpt::net
